"""The command line with input-output models: fit, simulate, validate, equations, model files."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from taylorid import ModelFileError, TaylorIOModel, load_model, save_model
from taylorid.files import FORMAT_VERSION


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


def _csv(path, cols, names):
    rows = np.column_stack(cols)
    path.write_text(
        ",".join(names) + "\n" + "\n".join(",".join(repr(float(v)) for v in r) for r in rows) + "\n"
    )
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory, duffing_map):
    d = tmp_path_factory.mktemp("io")
    rng = np.random.default_rng(5)
    u = 0.3 * rng.normal(size=4000)
    y = duffing_map(u)
    t = 4.0 * np.arange(4000)
    return {
        "dir": d,
        "est": _csv(d / "est.csv", [t[:3000], u[:3000], y[:3000]], ["t", "force", "pos"]),
        "val": _csv(d / "val.csv", [t[3000:], u[3000:], y[3000:]], ["t", "force", "pos"]),
        "inputs_only": _csv(d / "u.csv", [u[3000:]], ["force"]),
        "y": y,
    }


@pytest.fixture(scope="module")
def fitted(files):
    out = files["dir"] / "m.json"
    proc = run("fit", files["est"], "--input", "force", "--output", "pos", "--dt", 4,
               "--states", 2, "--max-iter", 40, "-o", out, "--json", check=0)  # fmt: skip
    return out, json.loads(proc.stdout)


def test_fit_writes_a_version_3_io_model(fitted):
    out, payload = fitted
    doc = json.loads(out.read_text())
    assert doc["version"] == FORMAT_VERSION == 3 and doc["kind"] == "io"
    assert set(doc["model"]) == {"params", "system"}  # the estimator's parameters, its system
    assert doc["model"]["system"]["structure"]["kind"] in ("state-space", "branched", "hysteretic")
    assert doc["provenance"]["columns"] == {"inputs": ["force"], "outputs": ["pos"], "time": None}
    assert payload["diagnostics"]["n_parameters"] > 0
    assert payload["equations"][0].startswith("x1[k+1] = ")


def test_simulate_writes_a_column_per_output_from_the_init_window(files, fitted):
    out, _ = fitted
    sim = files["dir"] / "sim.csv"
    run("simulate", out, files["val"], "--init-window", 4, "-o", sim, check=0)
    lines = sim.read_text().splitlines()
    assert lines[0] == "pos" and len(lines) == 1001
    ysim = np.array([float(v) for v in lines[1:]])
    y = files["y"][3000:]
    assert np.sqrt(np.mean((ysim[4:] - y[4:]) ** 2)) < 1e-3 * np.std(y) * 10


def test_simulate_from_rest_without_outputs_in_the_file(files, fitted):
    out, _ = fitted
    proc = run("simulate", out, files["inputs_only"], check=0)
    assert proc.stdout.splitlines()[0] == "pos" and len(proc.stdout.splitlines()) == 1001
    bad = run("simulate", out, files["inputs_only"], "--init-window", 4)
    assert bad.returncode == 2 and "has no column named 'pos'" in bad.stderr


def test_validate_and_equations(files, fitted):
    out, _ = fitted
    proc = run("validate", out, files["val"], "--init-window", 10, "--json", check=0)
    row = json.loads(proc.stdout)["rows"][0]
    assert row["output"] == "pos" and row["free_run_fit_percent"] > 99.0
    text = run("equations", out, check=0).stdout
    assert "pos~[k] = " in text and "force~ = (force" in text
    tex = run("equations", out, "--format", "latex", check=0).stdout
    assert tex.startswith("\\begin{aligned}") and "\\text{pos}" in tex
    code = run("equations", out, "--format", "python", check=0).stdout
    namespace: dict = {}
    exec(compile(code, "io_model.py", "exec"), namespace)  # our own export, checked below
    model = load_model(out)
    x, u = np.full(model.n_states_, 0.1), np.array([0.3])
    np.testing.assert_allclose(namespace["g"](0, x, u), model.system_.g(0, x, u), atol=1e-12)
    bad = run("equations", out, "--format", "fortran")
    assert bad.returncode == 2 and "format must be one of text, latex, python, c" in bad.stderr


def test_lagged_form_from_the_command_line(files):
    out = files["dir"] / "lag.json"
    run("fit", files["est"], "-u", "force", "-y", "pos", "--time", "t", "--lags", "2,2",
        "--max-iter", 10, "-o", out, check=0)  # fmt: skip
    model = load_model(out)
    assert model.structure == "lagged" and model.dt_ == 4.0
    assert run("validate", out, files["val"], check=0).stdout.count("pos") == 1


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--input", "force", "--output", "pos", "--states", "two"], "--states takes"),
        (["--input", "force", "--output", "pos", "--lags", "2"], "--lags takes NA,NB"),
        (["--input", "force", "--output", "nope"], "has no column 'nope'"),
        (["--input", "force"], "give --state columns"),
        (["--input", "force", "--output", "pos", "--time", "t", "--dt", "4"], "not both"),
        (["--input", "force", "--output", "pos", "--branches", "sign"], "a sign has no deriv"),
        (
            ["--input", "force", "--output", "pos", "--lags", "2,2", "--branches", "abs,sign"],
            "a sign has no derivative",
        ),
        (["--state", "pos", "--time", "t", "--branches", "tanh"], "--branches is for input"),
        (["--state", "pos", "--time", "t", "--no-prune"], "--prune is for input"),
        (["--input", "force", "--output", "pos", "--hysteresis", "yes"], "auto, on or off"),
        (["--input", "force", "--output", "pos", "--output-map", "cubic"], "auto, linear or"),
        (
            ["--input", "force", "--output", "pos", "--lags", "2,2", "--output-map", "taylor"],
            "--output-map applies to the state form",
        ),
        (["--state", "pos", "--time", "t", "--output-map", "taylor"], "--output-map is for input"),
        (
            ["--input", "force", "--output", "pos", "--lags", "2,2", "--hysteresis", "on"],
            "--hysteresis applies to the state form",
        ),
    ],
)
def test_user_errors_are_one_line(files, args, message):
    proc = run("fit", files["est"], *args, "-o", files["dir"] / "never.json")
    assert proc.returncode == 2 and message in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert not (files["dir"] / "never.json").exists()


def test_init_window_too_short_is_refused(files, fitted):
    out, _ = fitted
    proc = run("simulate", out, files["val"], "--init-window", 1)
    assert proc.returncode == 2 and "needs at least 2 samples" in proc.stderr


def test_round_trip_and_old_files(files, fitted, tmp_path):
    out, _ = fitted
    model = load_model(out)
    save_model(model, tmp_path / "again.json")
    again = load_model(tmp_path / "again.json")
    u = np.linspace(-0.3, 0.3, 200)[:, None]
    assert np.array_equal(model.predict(u), again.predict(u))
    # a version-1 file (a measured-state model, no "kind") still loads
    from taylorid import TaylorModel

    t = np.linspace(0, 10, 1001)
    tm = TaylorModel(degrees=(1,)).fit(np.column_stack([np.sin(t), np.cos(t)]), t=t)
    tm.save(tmp_path / "v2.json")
    doc = json.loads((tmp_path / "v2.json").read_text())
    doc["version"] = 1
    del doc["kind"]
    (tmp_path / "v1.json").write_text(json.dumps(doc))
    assert isinstance(load_model(tmp_path / "v1.json"), TaylorModel)


def _tampered(src, tmp_path, change):
    doc = json.loads(src.read_text())
    change(doc["model"])
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    return path


def _structure(m):
    return m["system"]["structure"]


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda m: _structure(m).update(coef=[[float("nan")] * len(_structure(m)["coef"][0])]
                                        * len(_structure(m)["coef"])), "system.structure.coef"),
        (lambda m: _structure(m).update(coef=_structure(m)["coef"][:1]), "system.structure.coef"),
        (lambda m: m["system"].update(output_names=["pos\n    import os"]),
         "system.output_names[0]"),
        (lambda m: m["system"].update(input_names=[7]), "system.input_names[0]"),
        (lambda m: _structure(m)["basis_f"].update(degrees=[0, 1, 9], n_vars=200),
         "system.structure.basis_f.degrees"),
        (lambda m: _structure(m)["basis_f"].update(degrees=[3, 3]),
         "system.structure.basis_f.degrees"),
        (lambda m: _structure(m)["basis_f"].update(degrees=["3"]),
         "system.structure.basis_f.degrees[0]"),
        (lambda m: _structure(m).update(kind="pickle"), "system.structure.kind"),
        (lambda m: m["system"].update(dt=-1), "system.dt"),
        (lambda m: m["system"].update(time="sometimes"), "system.time"),
        (lambda m: m["system"]["scaling"].update(u_scale=[0.0]), "system.scaling.u_scale"),
        (lambda m: m["system"]["linear"].update(A=[[1.0]]), "system.linear.A"),
        (lambda m: m["system"].pop("substeps"), "system.substeps"),
        (lambda m: _structure(m).update(free=[[2] * len(_structure(m)["coef"][0])]
                                        * len(_structure(m)["coef"])), "system.structure.free"),
        (lambda m: _structure(m).update(free_output=[[1]]), "system.structure.free_output"),
        (lambda m: m["params"].update(max_iter=-1), "params"),
        (lambda m: m["params"].update(__class__="os.system"), "params.__class__"),
        (lambda m: m["params"].update(degrees={"a": 1}), "params.degrees"),
    ],
)  # fmt: skip
def test_tampered_model_files_are_refused_naming_the_field(fitted, tmp_path, change, field):
    out, _ = fitted
    path = _tampered(out, tmp_path, change)
    with pytest.raises(ModelFileError, match="field 'model." + re.escape(field)):
        load_model(path)
    proc = run("equations", path)
    assert proc.returncode == 2 and "bad.json" in proc.stderr


def test_a_small_file_declaring_a_huge_basis_is_refused_before_building(fitted, tmp_path):
    out, _ = fitted
    path = _tampered(out, tmp_path, lambda m: _structure(m)["basis_f"].update(n_vars=60000))
    with pytest.raises(ModelFileError, match="basis variables|at most"):
        load_model(path)


def test_python_api_save_load_of_the_lagged_form(tmp_path, duffing_map):
    rng = np.random.default_rng(2)
    u = 0.3 * rng.normal(size=1500)
    y = duffing_map(u)
    model = TaylorIOModel(structure="lagged", lags=(3, 3), max_iter=5).fit(u, y)
    save_model(model, tmp_path / "lag.json")
    again = load_model(tmp_path / "lag.json")
    a = model.predict(u[1000:], y[1000:], init_window=3)
    b = again.predict(u[1000:], y[1000:], init_window=3)
    assert np.array_equal(a, b)
    assert again.feature_names_ == model.feature_names_


def test_fit_on_a_dask_scheduler_gives_the_in_process_model(files, fitted):
    pytest.importorskip("distributed")
    from dask.distributed import LocalCluster

    out = files["dir"] / "m_dask.json"
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        proc = run("fit", files["est"], "--input", "force", "--output", "pos", "--dt", 4,
                   "--states", 2, "--max-iter", 40, "-o", out, "--json",
                   "--scheduler", cluster.scheduler_address, check=0)  # fmt: skip
    d = json.loads(proc.stdout)["diagnostics"]
    assert "(2 workers)" in d["window_sums"]
    assert fitted[1]["diagnostics"]["window_sums"] == "this process"
    assert d["held_out_mse"] == pytest.approx(fitted[1]["diagnostics"]["held_out_mse"], rel=1e-9)


def test_an_unreachable_scheduler_is_one_line_before_the_file_is_read(files, tmp_path):
    pytest.importorskip("distributed")
    proc = run("fit", tmp_path / "absent.csv", "--input", "force", "--output", "pos",
               "--scheduler", "tcp://127.0.0.1:9", "-o", tmp_path / "m.json")  # fmt: skip
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--scheduler 'tcp://127.0.0.1:9'" in lines[0], proc.stderr
    proc = run("fit", files["est"], "--state", "pos", "--input", "force", "--dt", 4,
               "--scheduler", "tcp://127.0.0.1:9", "-o", tmp_path / "m.json")  # fmt: skip
    assert proc.returncode == 2 and "--scheduler" in proc.stderr and "Traceback" not in proc.stderr


def test_validate_compares_several_models_on_one_file(files, fitted, tmp_path):
    out, _ = fitted
    lin = tmp_path / "lin.json"
    run(
        "fit",
        files["est"],
        "-u",
        "force",
        "-y",
        "pos",
        "--dt",
        4,
        "--states",
        2,
        "--degrees",
        1,
        "--branches",
        "none",
        "--hysteresis",
        "off",
        "--max-iter",
        10,
        "-o",
        lin,
        check=0,
    )
    page, plot = tmp_path / "cmp.html", tmp_path / "cmp.png"
    proc = run(
        "validate",
        out,
        lin,
        files["val"],
        "-u",
        "force",
        "-y",
        "pos",
        "--json",
        "--report",
        page,
        "--plot",
        plot,
        check=0,
    )
    payload = json.loads(proc.stdout)
    models = [r["model"] for r in payload["rows"]]
    assert models == ["m.json", "lin.json", "linear start"]
    fit = {r["model"]: r["fit_percent"] for r in payload["rows"]}
    assert payload["best"] == "m.json" and fit["m.json"] > fit["lin.json"]  # the cubic map
    text = page.read_text()
    assert "<td>lin.json</td>" in text and "<h2>Verdict</h2>" in text
    assert plot.stat().st_size > 10_000
    bad = run("validate", out, files["val"].with_name("nope.json"), files["val"], check=2)
    assert bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr
    alone = run("validate", files["val"], check=2)
    assert "MODEL... DATA" in alone.stderr


def test_fit_help_is_grouped_by_kind_of_model():
    text = run("fit", "--help", check=0).stdout
    heads = [ln for ln in text.splitlines() if ln and not ln.startswith(" ") and ln.endswith(":")]
    assert heads[1:4] == [
        "Data, model file and basis:",
        "Measured-state models (with --state):",
        "Input-output models (without --state):",
    ]
    io_part = text.split("Input-output models (without --state):")[1]
    assert "--states" in io_part and "--solver" not in io_part


def test_an_io_fit_without_a_sample_time_says_what_it_assumed(files, tmp_path):
    proc = run(
        "fit",
        files["est"],
        "-u",
        "force",
        "-y",
        "pos",
        "--states",
        1,
        "--degrees",
        1,
        "--max-iter",
        2,
        "-o",
        tmp_path / "m.json",
        check=0,
    )
    assert "no --dt and no --time column" in proc.stderr
    timed = run(
        "fit",
        files["est"],
        "-u",
        "force",
        "-y",
        "pos",
        "--time",
        "t",
        "--states",
        1,
        "--degrees",
        1,
        "--max-iter",
        2,
        "-o",
        tmp_path / "t.json",
        check=0,
    )
    assert "no --dt" not in timed.stderr


def test_linearize_says_its_units(fitted):
    out, _ = fitted
    text = run("linearize", out, check=0).stdout
    assert "units: x is the model's scaled latent state" in text


def test_fit_says_the_output_map_it_chose_and_the_file_runs(tmp_path, blind_drive):
    """A speed read without its sign: the fit returns a polynomial output map from the
    internal signal, says so, and the file it writes simulates; `--output-map linear`
    keeps the linear map."""
    u = np.repeat(np.random.default_rng(5).normal(size=100), 5)
    est = _csv(tmp_path / "est.csv", [u, blind_drive(u, 6)], ["volts", "speed"])
    out = tmp_path / "m.json"
    proc = run("fit", est, "--input", "volts", "--output", "speed", "--dt", 0.02, "-o", out,
               check=0)  # fmt: skip
    assert "a polynomial output map (its linear part from the output's internal signal)" in (
        proc.stdout
    )
    assert load_model(out).diagnostics_["output_map"]["chosen"] == "internal signal"
    run("simulate", out, est, "-o", tmp_path / "sim.csv", check=0)
    assert len((tmp_path / "sim.csv").read_text().splitlines()) == 501
    linear = run("fit", est, "--input", "volts", "--output", "speed", "--dt", 0.02,
                 "--output-map", "linear", "-o", tmp_path / "l.json", check=0)  # fmt: skip
    assert "output map" not in linear.stdout
    assert "output_map" not in load_model(tmp_path / "l.json").diagnostics_
