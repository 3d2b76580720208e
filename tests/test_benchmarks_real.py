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
    # measured: 0.208 / 0.245 / 0.205 mV (the cubic with three tanh branches; the cubic
    # alone 0.227 / 0.263 / 0.233); linear 6.95 / 14.4 / 6.59 mV
    assert ours["multisine"] < 0.24 and ours["arrow_full"] < 0.28
    assert ours["arrow_no_extrapolation"] < 0.24
    assert 6.0 < linear["multisine"] < 8.0  # our linear model matches the published LTI figure
    assert not res.info["chosen"].startswith("taylorid linear")
    assert res.models[res.info["chosen"]].n_states_ == 2  # chosen on estimation data


def test_emps_measured_figures(results):
    res = results["emps"]
    ours, linear = _ours(res), _linear(res)
    # measured 4.97 mm (the cubic), linear 20.4 (target 3.0). Held-out blocks started from
    # their own first samples chose a branch model that drifts to 51 mm: the held-out
    # score now runs each record whole, so the drift of this integrating plant counts
    assert ours["pulses"] < 5.5
    assert ours["pulses"] < 0.5 * linear["pulses"]


def test_daisy_and_bouc_wen_measured_figures(results):
    daisy = results["daisy_robot_arm"]
    # measured 0.00942: every Taylor candidate of 7 states on 410 samples is no better on
    # the held-out tail than the linear model, which is returned (0.0109 two versions ago)
    assert _ours(daisy)["last_512"] < 0.0105
    bw, bw_linear = _ours(results["bouc_wen"]), _linear(results["bouc_wen"])
    # measured 4.77e-5 / 6.90e-6 m with three tanh branches beside the cubic (the cubic
    # alone 9.08e-5 / 6.29e-5; target 3e-5); linear 1.55e-4 / 1.68e-4
    assert bw["multisine"] < 5.5e-5 and bw["sinesweep"] < 1.2e-5
    assert bw["sinesweep"] < 0.1 * bw_linear["sinesweep"]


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
