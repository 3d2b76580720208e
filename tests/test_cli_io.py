"""Command line, data files and model files, end to end."""

import json
import subprocess
import sys

import numpy as np
import pytest
import scipy.io
from typer.testing import CliRunner

from taylorid import DataError, ModelFileError, TaylorModel, Term, load_model
from taylorid.cli import app
from taylorid.files import read_table
from taylorid.studies.systems import Duffing


def run(*args, check=None):
    proc = subprocess.run(
        [sys.executable, "-m", "taylorid.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    if check is not None:
        assert proc.returncode == check, (proc.returncode, proc.stderr)
    return proc


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    t = np.linspace(0, 30, 3001)
    sim = Duffing().simulate(t, 0.8 * np.sin(0.7 * t) + 0.5 * np.sin(2.3 * t), x0=[0.5, 0.0])
    y = sim.x[:, 0] + 0.1 * sim.x[:, 1] ** 3
    rows = np.column_stack([t, sim.x, sim.u, y])
    names = ["time", "pos", "vel", "force", "meas"]
    fit_csv = d / "fit.csv"
    fit_csv.write_text(
        ",".join(names)
        + "\n"
        + "\n".join(",".join(repr(float(v)) for v in r) for r in rows[:2000])
        + "\n"
    )
    val_csv = d / "val.csv"
    val_csv.write_text(
        ",".join(names)
        + "\n"
        + "\n".join(",".join(repr(float(v)) for v in r) for r in rows[2000:])
        + "\n"
    )
    return d, fit_csv, val_csv, rows, names


def test_fit_save_load_predict_gives_identical_numbers(logs, tmp_path):
    _d, fit_csv, val_csv, _rows, _names = logs
    model_file = tmp_path / "m.json"
    proc = run(
        "fit",
        fit_csv,
        "--state",
        "pos,vel",
        "--input",
        "force",
        "--time",
        "time",
        "--output",
        "meas",
        "--term",
        "tanh:vel:0.1",
        "-o",
        model_file,
        check=0,
    )
    assert "pos' = 1.0000 vel" in proc.stdout and "wrote" in proc.stdout
    # the same fit in Python
    tab = read_table(fit_csv)
    x, _ = tab.columns(["pos", "vel"])
    u, _ = tab.columns(["force"])
    y, _ = tab.columns(["meas"])
    py = TaylorModel(extra_terms=[Term("tanh", 1, 0.1)], differentiation="auto").fit(
        x,
        u,
        t=tab.columns(["time"])[0][:, 0],
        y=y,
        state_names=["pos", "vel"],
        input_names=["force"],
        output_names=["meas"],
    )
    loaded = load_model(model_file)
    np.testing.assert_array_equal(loaded.coef_, py.coef_)
    out_csv = tmp_path / "pred.csv"
    run("predict", model_file, val_csv, "-o", out_csv, check=0)
    got = np.loadtxt(out_csv, delimiter=",", skiprows=1)
    vx, _ = read_table(val_csv).columns(["pos", "vel"])
    vu, _ = read_table(val_csv).columns(["force"])
    want = np.column_stack([py.predict(vx, vu), py.predict_output(vx, vu)])
    np.testing.assert_array_equal(got, want)  # bit for bit through the JSON file and CSV
    assert open(out_csv).readline().strip() == "pos_dot,vel_dot,meas_pred"
    # provenance is recorded
    doc = json.loads(model_file.read_text())
    assert (
        doc["provenance"]["data_file"] == "fit.csv" and len(doc["provenance"]["data_sha256"]) == 64
    )
    assert doc["provenance"]["columns"]["inputs"] == ["force"]


def test_simulate_validate_equations(logs, tmp_path):
    _d, fit_csv, val_csv, rows, _names = logs
    m = tmp_path / "m.json"
    run("fit", fit_csv, "-x", "pos", "-x", "vel", "-u", "force", "-t", "time", "-o", m, check=0)
    sim_csv = tmp_path / "sim.csv"
    run("simulate", m, val_csv, "-o", sim_csv, check=0)
    sim = np.loadtxt(sim_csv, delimiter=",", skiprows=1)
    np.testing.assert_allclose(sim[:, 1:3], rows[2000:, 1:3], atol=2e-3)
    proc = run(
        "validate",
        m,
        val_csv,
        "--json",
        "--report",
        tmp_path / "r.html",
        "--plot",
        tmp_path / "p.png",
        check=0,
    )
    payload = json.loads(proc.stdout)
    assert payload["success"] and all(r["free_run_nrmse"] < 0.01 for r in payload["rows"])
    page = (tmp_path / "r.html").read_text()
    # free run with error curves, derivative fit with histograms, residual analysis
    assert page.count("data:image/png;base64,") == 3 and "95 % CI" in page
    assert "Residual whiteness" in page and "Equations" in page
    assert (tmp_path / "p.png").stat().st_size > 5000
    latex = run("equations", m, "--format", "latex", "--min-contribution", "1e-3", check=0).stdout
    assert "\\dot{\\text{pos}} &= 1\\,\\text{vel}" in latex
    code = run("equations", m, "--format", "python", check=0).stdout
    ns: dict = {}
    exec(compile(code, "exported", "exec"), ns)  # the user's own exported code, not a model load
    model = load_model(m)
    z = rows[2100]
    np.testing.assert_allclose(
        ns["f"](0.0, z[1:3], z[3:4]), model.f(0.0, z[1:3], z[3:4]), rtol=1e-12
    )


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (
            ["fit", "{fit}", "--state", "pos,nope", "--time", "time", "-o", "{tmp}/m.json"],
            "no column 'nope'; its columns are: 'time', 'pos', 'vel', 'force', 'meas'",
        ),
        (
            ["fit", "{fit}", "--state", "9", "--time", "time", "-o", "{tmp}/m.json"],
            "column index 9 is out of range",
        ),
        (
            ["fit", "{missing}", "--state", "pos", "--time", "time", "-o", "{tmp}/m.json"],
            "data file not found",
        ),
        (
            ["fit", "{bad}", "--state", "pos", "--time", "time", "-o", "{tmp}/m.json"],
            "non-numeric value 'oops' in column 'vel' (index 2), line 4",
        ),
        (
            ["fit", "{fit}", "--state", "pos", "-o", "{tmp}/m.json"],
            "give --time COL or --dt SECONDS",
        ),
        (
            [
                "fit",
                "{fit}",
                "--state",
                "pos",
                "--time",
                "time",
                "--degrees",
                "1,x",
                "-o",
                "{tmp}/m.json",
            ],
            "--degrees takes integers",
        ),
        (
            [
                "fit",
                "{fit}",
                "--state",
                "pos",
                "--time",
                "time",
                "--solver",
                "magic",
                "-o",
                "{tmp}/m.json",
            ],
            "--solver must be",
        ),
        (
            ["fit", "{unknown}", "--state", "pos", "--time", "time", "-o", "{tmp}/m.json"],
            "unknown data format '.xyz'",
        ),
        (["predict", "{tmp}/absent.json", "{fit}"], "model file not found"),
        (["predict", "{truncated}", "{fit}"], "invalid JSON at line"),
        (["predict", "{future}", "{fit}"], "format version 99, written by a newer taylorid"),
        (["equations", "{tampered}"], "do not match the basis"),
        (["fit", "{fit}", "--bogus"], "No such option"),
    ],
)
def test_user_errors_exit_2_with_one_line(logs, tmp_path, args, needle):
    _d, fit_csv, _val_csv, _rows, _names = logs
    bad = tmp_path / "bad.csv"
    lines = fit_csv.read_text().splitlines()
    lines[3] = lines[3].split(",")[0] + ",0.1,oops,0.0,0.0"
    bad.write_text("\n".join(lines[:20]) + "\n")
    (tmp_path / "x.xyz").write_text("1,2\n")
    good = tmp_path / "good.json"
    run(
        "fit",
        fit_csv,
        "--state",
        "pos,vel",
        "--input",
        "force",
        "--time",
        "time",
        "-o",
        good,
        check=0,
    )
    text = good.read_text()
    (tmp_path / "trunc.json").write_text(text[: len(text) // 2])
    future = json.loads(text)
    future["version"] = 99
    (tmp_path / "future.json").write_text(json.dumps(future))
    tampered = json.loads(text)
    tampered["model"]["feature_names"][0] = "evil()"
    (tmp_path / "tampered.json").write_text(json.dumps(tampered))
    subs = {
        "{fit}": str(fit_csv),
        "{tmp}": str(tmp_path),
        "{missing}": str(tmp_path / "none.csv"),
        "{bad}": str(bad),
        "{unknown}": str(tmp_path / "x.xyz"),
        "{truncated}": str(tmp_path / "trunc.json"),
        "{future}": str(tmp_path / "future.json"),
        "{tampered}": str(tmp_path / "tampered.json"),
    }
    argv = []
    for a in args:
        for k, v in subs.items():
            a = a.replace(k, v)
        argv.append(a)
    proc = run(*argv)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    err = proc.stderr.strip()
    assert needle in err
    if needle != "No such option":  # usage errors print typer's usage block
        assert len(err.splitlines()) == 1


def test_interrupted_save_leaves_old_model_readable(logs, tmp_path, monkeypatch):
    _, fit_csv, *_ = logs
    tab = read_table(fit_csv)
    x, _ = tab.columns(["pos", "vel"])
    t = tab.columns(["time"])[0][:, 0]
    path = tmp_path / "m.json"
    old = TaylorModel(degrees=(1,)).fit(x, t=t)
    old.save(path)
    before = path.read_bytes()
    new = TaylorModel(degrees=(1, 3)).fit(x, t=t)
    import taylorid.files._safe as tio

    def boom(*a, **k):
        raise KeyboardInterrupt  # the user pressed Ctrl-C half way through writing

    monkeypatch.setattr(tio.os, "fsync", boom)
    with pytest.raises(KeyboardInterrupt):
        new.save(path)
    assert path.read_bytes() == before
    assert load_model(path).feature_names_ == old.feature_names_
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]  # no temporary left behind


def test_unregistered_callable_refuses_to_save(tmp_path):
    t = np.linspace(0, 5, 501)
    x = np.column_stack([np.sin(t), np.cos(t)])
    m = TaylorModel(degrees=(1,), extra_terms=[("mine", lambda z: z[:, 0] ** 2)]).fit(x, t=t)
    with pytest.raises(ModelFileError, match="Cannot save extra term 'mine'.*Term objects"):
        m.save(tmp_path / "m.json")
    assert not (tmp_path / "m.json").exists()


def test_model_file_round_trip_every_kind(tmp_path):
    t = np.linspace(0, 20, 2001)
    sim = Duffing().simulate(t, np.sin(t))
    for model in (
        TaylorModel(include_bias=True).fit(sim.x, sim.u, t=t),
        TaylorModel(time="discrete", degrees=(1, 2, 3)).fit(sim.x, sim.u),
        TaylorModel(formulation="integral", keep_terms="odd", degrees=(1, 2, 3)).fit(
            sim.x, sim.u, t=t
        ),
        TaylorModel(extra_terms=[Term("sign", 1), Term("abs_times", 0)]).fit(
            sim.x, sim.u, t=t, y=sim.x[:, :1]
        ),
    ):
        path = tmp_path / "m.json"
        model.save(path)
        back = TaylorModel.load(path)
        np.testing.assert_array_equal(back.predict(sim.x, sim.u), model.predict(sim.x, sim.u))
        assert back.equations() == model.equations()
        assert back.time == model.time and back.formulation == model.formulation


def test_data_formats(tmp_path, shared_data):
    t = np.arange(5) * 0.1
    scipy.io.savemat(tmp_path / "a.mat", {"t": t, "x": np.sin(t)[None, :]})
    np.savez(tmp_path / "a.npz", t=t, x=np.sin(t))
    (tmp_path / "a.tsv").write_text(
        "t\tx\n" + "\n".join(f"{a}\t{b}" for a, b in zip(t, np.sin(t), strict=True))
    )
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"t": t, "x": np.sin(t)}), tmp_path / "a.parquet")
    import h5py

    with h5py.File(tmp_path / "v73.mat", "w") as fh:  # MATLAB v7.3 files are HDF5
        fh["t"] = t[None, :]
        fh["x"] = np.sin(t)[None, :]
    for f in ("a.mat", "a.npz", "a.tsv", "a.parquet"):
        tab = read_table(tmp_path / f)
        np.testing.assert_allclose(tab.columns(["t", "x"])[0], np.column_stack([t, np.sin(t)]))
    # real benchmark files: quoted header and a trailing comma; empty cells; no header
    sb = read_table(shared_data / "silverbox" / "SNLS80mV.csv")
    assert sb.names == ["V1", "V2"] and sb.data.shape == (131072, 2)
    sch = read_table(shared_data / "silverbox" / "Schroeder80mV.csv")
    assert np.isnan(sch.data[1, 0]) and np.isfinite(sch.data[:, 2]).all()
    arm = read_table(shared_data / "daisy_robot_arm" / "robot_arm.dat")
    assert arm.data.shape == (1024, 2)
    with pytest.raises(DataError, match="only 1 columns|out of range"):
        read_table(tmp_path / "a.npz").column_index(7)


def test_typer_runner_version_and_help():
    runner = CliRunner()
    assert runner.invoke(app, ["--version"]).output.startswith("taylorid ")
    for cmd in (
        "fit",
        "predict",
        "simulate",
        "validate",
        "equations",
        "reproduce",
        "demo",
        "noise-study",
    ):
        r = runner.invoke(app, [cmd, "--help"])
        assert r.exit_code == 0 and "Examples:\n\n    taylorid " + cmd in r.output, cmd
        assert "<bool>" not in r.output, cmd  # plain Click help: flag pairs, no type clutter


def test_cli_streams_parquet_logs(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    t = np.linspace(0, 30, 6001)
    sim = Duffing().simulate(t, np.sin(0.7 * t) + 0.5 * np.sin(2.3 * t), x0=[0.5, 0.0])
    cols = {
        "t": t,
        "p": sim.x[:, 0],
        "v": sim.x[:, 1],
        "f": sim.u[:, 0],
        "dp": sim.x_dot[:, 0],
        "dv": sim.x_dot[:, 1],
    }
    pq.write_table(pa.table(cols), tmp_path / "log.parquet", row_group_size=1000)
    proc = run(
        "fit",
        tmp_path / "log.parquet",
        "-x",
        "p,v",
        "-u",
        "f",
        "--state-dot",
        "dp,dv",
        "-t",
        "t",
        "-o",
        tmp_path / "m.json",
        check=0,
    )
    assert "streamed" in proc.stdout
    m = load_model(tmp_path / "m.json")
    np.testing.assert_allclose(m.coef_, Duffing().taylor_coefficients(), atol=1e-8)
