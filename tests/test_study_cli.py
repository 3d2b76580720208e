import json
import subprocess
import sys

import numpy as np
from typer.testing import CliRunner

from taylorid.cli import app
from taylorid.studies.paper import reproduce


def test_reproduce_end_to_end_small(tmp_path):
    res = reproduce(tmp_path, duration=3.0, n_random=30, spacings=(1, 5), figures=True)
    names = {r["config"] for r in res.rows}
    assert {"Start=1", "Sa=5", "d_optimal Test=3", "lstsq Test=3", "random Test=2"} <= names
    for f in ("study.csv", "study.md", "correlation.json"):
        assert (tmp_path / f).stat().st_size > 100
    assert len(list(tmp_path.glob("fig_*.png"))) >= 10
    corr = json.loads((tmp_path / "correlation.json").read_text())
    assert [c["noise"] for c in corr["by_noise"]] == [0.0, 0.01]
    assert all(-1 <= c["spearman_rho"] <= 1 and c["n_subsets"] == 30 for c in corr["by_noise"])
    rows = {r["config"]: r for r in res.rows}
    # the paper's findings that hold here: spacing raises |det A| and lowers the error
    assert rows["Sa=5"]["log10_abs_det"] > rows["Sa=1"]["log10_abs_det"]
    assert rows["Sa=5"]["nrmse_mean"] < rows["Sa=1"]["nrmse_mean"]
    # a two-level input makes Vm^3 = Vm: rank deficient whatever the samples
    assert rows["lstsq Test=1"]["rank"] < 62
    assert rows["d_optimal Test=3"]["nrmse_mean"] < rows["random Test=3"]["nrmse_mean"]
    assert "| Sa=5 |" in res.markdown()


def test_cli_version_and_help():
    runner = CliRunner()
    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and r.output.startswith("taylorid ")
    r = runner.invoke(app, ["demo", "--help"])
    assert r.exit_code == 0 and "    taylorid demo --out demo-output" in r.output
    assert "--figure / --no-figure" in r.output


def test_demo_through_a_real_subprocess(tmp_path):
    out = tmp_path / "demo"
    proc = subprocess.run(
        [sys.executable, "-m", "taylorid.cli", "demo", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Validation on test2-multisine" in proc.stdout
    assert (out / "demo.png").stat().st_size > 10_000
    data = np.genfromtxt(out / "robot_test3.csv", delimiter=",", names=True)
    assert data.shape == (10001,) and "d_Ia" in data.dtype.names
    # the true-term table: every identified true coefficient within 1 %
    rel = [
        float(line.split()[-1])
        for line in proc.stdout.splitlines()
        if line.strip().endswith(tuple("0123456789")) and "e-" in line.split()[-1]
    ]
    assert rel and max(rel) < 1e-2


def test_user_error_is_one_line_exit_2(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "taylorid.cli", "reproduce", "--n-random", "abc"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr


def test_reproduce_reports_progress(tmp_path):
    calls = []
    reproduce(
        None,
        duration=1.0,
        n_random=5,
        spacings=(1,),
        figures=False,
        progress=lambda msg, done, total: calls.append((msg, done, total)),
    )
    dones = [d for _, d, _ in calls]
    assert dones == sorted(dones) and dones[0] == 0
    assert all(d < t for _, d, t in calls)
    assert calls[-1][0] == "done" and calls[-1][1] == calls[-1][2] - 1
