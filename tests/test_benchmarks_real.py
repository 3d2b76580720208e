"""Real benchmark data (../shared/data): loaders, and the benchmark command end to end.

The measured figures are in ``test_real_<benchmark>.py``, one file per benchmark's fit,
so that the test workers share them. Thresholds are the figures measured with
``taylorid benchmark NAME`` plus a margin, so a regression fails. Published figures are
in each SOURCE.md.
"""

import numpy as np
import pytest

from taylorid import DataError
from taylorid.studies.datasets import load_benchmark


def test_silverbox_loader_follows_the_protocol(shared_data):
    b = load_benchmark("silverbox", shared_data / "silverbox")
    assert len(b.train[0].y) == 65062 and len(b.tests["multisine"].y) == 21688
    assert (
        len(b.tests["arrow_full"].y) == 40475 and len(b.tests["arrow_no_extrapolation"].y) == 32000
    )
    assert b.ts == pytest.approx(1.6384e-3) and b.init_window == 50
    assert b.score(b.tests["multisine"].y, 0 * b.tests["multisine"].y) == pytest.approx(
        1000 * np.sqrt(np.mean(b.tests["multisine"].y[50:] ** 2))
    )


@pytest.mark.parametrize(
    ("name", "train", "tests"),
    [
        ("emps", [24841], {"pulses": 24841}),
        ("daisy_robot_arm", [512], {"last_512": 512}),
        ("bouc_wen", [40960], {"multisine": 8192, "sinesweep": 153000}),
        ("cascaded_tanks", [1024], {"validation": 1024}),
        ("wiener_hammerstein_2009", [100000], {"test": 78800}),
    ],
)
def test_other_loaders(shared_data, name, train, tests):
    b = load_benchmark(name, shared_data / name)
    assert [len(r.y) for r in b.train] == train
    assert {k: len(v.y) for k, v in b.tests.items()} == tests
    assert all(r.u.ndim == 2 for r in [*b.train, *b.tests.values()])


def test_loader_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="benchmark folder not found"):
        load_benchmark("silverbox", tmp_path / "nowhere")
    with pytest.raises(DataError, match=r"lacks the benchmark file\(s\): SNLS80mV.mat"):
        load_benchmark("silverbox", tmp_path)
    with pytest.raises(ValueError, match="Unknown benchmark 'wh'"):
        load_benchmark("wh", tmp_path)


def test_a_periodic_test_set_is_scored_on_the_models_steady_state():
    """Bouc-Wen's multisine test is "one steady-state period" (its document): a model is
    compared with it in its own periodic steady state, not in its transient from rest. A
    lightly damped linear model (pole radius 0.995) keeps its start for ~1,000 samples of a
    200-sample period; the steady state comes from repeating the period."""
    from taylorid import TaylorIOModel
    from taylorid.studies.benchmarks import _simulate
    from taylorid.studies.datasets import Benchmark, Record

    rng = np.random.default_rng(0)
    u = rng.normal(size=(3000, 1))
    c, s = 0.995 * np.cos(0.3), 0.995 * np.sin(0.3)
    x, y = np.zeros(2), np.empty(3000)
    for k in range(3000):
        y[k] = x[0]
        x = np.array([c * x[0] - s * x[1], s * x[0] + c * x[1] + u[k, 0]])
    model = TaylorIOModel(degrees=(1,), n_states=2, max_iter=5).fit(u[:, 0], y)
    period = rng.normal(size=(200, 1))
    rec = Record(period, np.zeros(200), 1.0, "ms")
    common = dict(train=[], tests={"ms": rec}, ts=1.0, units={}, init_window=0, metric="",
                  scale=1.0)  # fmt: skip
    steady = _simulate(model, rec, Benchmark(name="p", periodic=("ms",), **common))
    rest = _simulate(model, rec, Benchmark(name="r", **common))
    long = model.simulate(np.tile(period, (40, 1)), x0=model.rest_state()).y[-200:, 0]
    np.testing.assert_allclose(steady, long, rtol=0, atol=1e-9 * np.abs(long).max())
    assert np.abs(rest - long).max() > 0.1 * np.abs(long).max()  # the transient, left out


def test_benchmark_command(shared_data, tmp_path):
    import json
    import subprocess
    import sys

    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "taylorid.cli",
            "benchmark",
            "daisy_robot_arm",
            "--data",
            str(shared_data / "daisy_robot_arm"),
            "--out",
            str(tmp_path),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    payload = json.loads(proc.stdout.split("\nwrote")[0])
    assert payload["metric"] == "RMSE [output units]"
    # measured 0.00575: a short record, its order chosen among whole fits (8 states halve
    # the held-out error of the order search's 7: 1.2e-4 against 1.15e-3); 0.0100 with 7
    chosen = next(iter(payload["scores"].values()))  # the model chosen on estimation data
    assert payload["fit"][next(iter(payload["fit"]))]["n_states"] == 8
    assert chosen["last_512"] < 0.0075
    assert (tmp_path / "benchmark_daisy_robot_arm.png").stat().st_size > 5000
    bad = subprocess.run(
        [sys.executable, "-m", "taylorid.cli", "benchmark", "silverbox", "--data", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "lacks the benchmark file" in bad.stderr
