"""Real benchmark data (../shared/data): loaders, recipes and measured figures.

Thresholds are the figures measured with ``taylorid benchmark NAME`` plus a
margin, so a regression fails. Published figures are in each SOURCE.md.
"""

import numpy as np
import pytest

from taylorid import DataError
from taylorid.studies.benchmarks import run_benchmark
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


@pytest.fixture(scope="module")
def results(shared_data):
    return {
        n: run_benchmark(n, shared_data / n)
        for n in ("silverbox", "emps", "daisy_robot_arm", "bouc_wen")
    }


def _ours(res):
    return next(iter(res.scores.values()))  # the model chosen on estimation data


def _linear(res):
    return res.scores["taylorid linear (same run)"]


def test_silverbox_measured_figures(results):
    res = results["silverbox"]
    ours, linear = _ours(res), _linear(res)
    # measured: 0.227 / 0.263 / 0.233 mV (targets 0.30); linear 6.95 / 14.4 / 6.59 mV
    assert ours["multisine"] < 0.30 and ours["arrow_full"] < 0.30
    assert ours["arrow_no_extrapolation"] < 0.30
    assert 6.0 < linear["multisine"] < 8.0  # our linear model matches the published LTI figure
    assert res.info["chosen"].startswith("taylorid latent state")
    assert res.models[res.info["chosen"]].n_states_ == 2  # chosen on estimation data


def test_emps_measured_figures(results):
    res = results["emps"]
    ours, linear = _ours(res), _linear(res)
    # measured 4.97 mm, linear 15.7 (target 3.0). With the tail alone held out (0.2's
    # split) the same pipeline gives 1.78 mm, with the order search of 0.2 4.01 mm: the
    # free run from a 20-sample init window of this integrating plant is that sensitive
    assert ours["pulses"] < 5.5
    assert ours["pulses"] < 0.5 * linear["pulses"]


def test_daisy_and_bouc_wen_measured_figures(results):
    daisy = results["daisy_robot_arm"]
    assert _ours(daisy)["last_512"] < 0.0565  # no worse than the old recipe; measured 0.0137
    bw = _ours(results["bouc_wen"])
    # measured 9.1e-5 / 6.3e-5 m (target 3e-5; the old recipe 1.57e-4 / 1.50e-4)
    assert bw["multisine"] < 1.0e-4 and bw["sinesweep"] < 7e-5
    # the held-out-best iterate ran away on the multisine test; the stress test caught it
    stress = results["bouc_wen"].models[results["bouc_wen"].info["chosen"]].diagnostics_
    assert stress["stress_test"]["rejected"] >= 1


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
    assert (tmp_path / "benchmark_daisy_robot_arm.png").stat().st_size > 5000
    bad = subprocess.run(
        [sys.executable, "-m", "taylorid.cli", "benchmark", "silverbox", "--data", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "lacks the benchmark file" in bad.stderr
