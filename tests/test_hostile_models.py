"""Hostile model files and parameters: the state-model schema, exporters that cannot be
injected, budgets checked before allocation, exit codes, and a fuzz of the model loader."""

import copy
import importlib.util
import json
import re
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taylorid import (
    DataError,
    ModelFileError,
    MonomialLibrary,
    TaylorModel,
    load_model,
)
from taylorid.cli import printable
from taylorid.reporting._printing import export_equations
from taylorid.solvers import LeastSquares

HOSTILE = "x\n    import os; os.system('echo pwned')  # \x1b[31m\\input{/etc/passwd}$\\write18{ls}"
#: What a name may hold and still reach an export: printable, so no line break, but every
#: character Python, LaTeX, C and HTML give a meaning to.
PRINTABLE_HOSTILE = "x    import os; os.system('echo pwned')  # \\input{/etc/passwd}$\\write18{ls}"


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "taylorid.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture(scope="module")
def state_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile")
    t = np.linspace(0, 10, 1001)
    x = np.column_stack([np.sin(t), np.cos(t)])
    u = np.sin(2 * t)[:, None]
    model = TaylorModel(degrees=(1, 3)).fit(
        x, u, t=t, y=x[:, :1], state_names=["a", "b"], input_names=["u"], output_names=["y"]
    )
    path = d / "m.json"
    model.save(path)
    data = d / "log.csv"
    data.write_text(
        "t,a,b,u\n"
        + "\n".join(",".join(repr(float(v)) for v in row) for row in np.column_stack([t, x, u]))
    )
    return path, data, model


def _tamper(src, tmp_path, change, name="bad.json"):
    doc = json.loads(src.read_text())
    change(doc["model"])
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


# ------------------------------------------------------------ state-model schema
@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda m: m.update(time="sideways"), "time"),
        (lambda m: m.update(time=None), "time"),
        (lambda m: m.update(formulation=3), "formulation"),
        (lambda m: m.update(degrees=[40], state_names=[f"s{i}" for i in range(8)]), "degrees"),
        (lambda m: m.update(degrees="13"), "degrees"),
        (lambda m: m.update(degrees=[1.5]), "degrees[0]"),
        (lambda m: m.update(state_names=[1, 2]), "state_names[0]"),
        (lambda m: m.update(state_names="ab"), "state_names"),
        (lambda m: m.update(input_names=["u\x1b[2J"]), "input_names[0]"),
        (lambda m: m.update(output_names=[["y"]]), "output_names[0]"),
        (lambda m: m.update(coef=[[float("nan")] * len(m["coef"][0])] * 2), "coef"),
        (lambda m: m.update(coef="nan"), "coef"),
        (lambda m: m.update(coef=[row[:-1] for row in m["coef"]]), "coef"),
        (lambda m: m.update(coef=[[[v] for v in row] for row in m["coef"]]), "coef"),
        (lambda m: m.update(coef=[[str(v) for v in row] for row in m["coef"]]), "coef"),
        (lambda m: m.update(coef_output=None), "coef_output"),
        (lambda m: m.update(support=m["support"][:-1]), "support"),
        (lambda m: m.update(support=[2] * len(m["support"])), "support[0]"),
        (lambda m: m.update(powers=[[9] * 3] * len(m["powers"])), "powers"),
        (lambda m: m.update(feature_names=list(reversed(m["feature_names"]))), "feature_names"),
        (lambda m: m.update(column_rms=[1.0]), "column_rms"),
        (lambda m: m.update(target_rms=[-1.0, 1.0, 1.0]), "target_rms"),
        (lambda m: m.update(state_scale=[[1.0, 1.0]]), "state_scale"),
        (lambda m: m.update(extra_terms=[{"kind": "exec", "var": 0}]), "extra_terms[0].kind"),
        (lambda m: m.update(extra_terms=[{"kind": "sign", "var": 99}]), "extra_terms[0].var"),
        (lambda m: m.update(extra_terms="sign"), "extra_terms"),
        (lambda m: m.update(differentiation=["fd"]), "differentiation"),
        (lambda m: m.update(differentiation="rm -rf"), "differentiation"),
        (lambda m: m.pop("coef"), "coef"),
    ],
)
def test_tampered_state_files_are_refused_naming_the_field(state_file, tmp_path, change, field):
    path = _tamper(state_file[0], tmp_path, change)
    with pytest.raises(ModelFileError, match=r"bad\.json: field 'model\." + re.escape(field) + "'"):
        load_model(path)


def test_every_kind_of_bad_document_is_one_model_file_error(tmp_path, state_file):
    good = json.loads(state_file[0].read_text())
    cases = {
        "list": [],
        "no format": {"version": 2},
        "bool version": {**good, "version": True},
        "future": {**good, "version": 99},
        "kind": {**good, "kind": "pickle"},
        "model list": {**good, "model": []},
    }
    for name, doc in cases.items():
        p = tmp_path / f"{name}.json"
        p.write_text(json.dumps(doc))
        with pytest.raises(ModelFileError, match=re.escape(p.name)):
            load_model(p)
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ModelFileError, match="nested too deeply|format"):
        load_model(deep)


def test_a_degree_40_file_is_refused_before_anything_is_built(state_file, tmp_path):
    eight = [f"s{i}" for i in range(8)]  # 8 states + 1 input at degree 40: 3.8e8 columns
    path = _tamper(state_file[0], tmp_path, lambda m: m.update(degrees=[40], state_names=eight))
    t0 = time.perf_counter()
    with pytest.raises(ModelFileError, match=r"basis of [\d,]+ columns; this reader takes at most"):
        load_model(path)
    assert time.perf_counter() - t0 < 5  # refused from the declared sizes, not after building


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_fuzzed_model_files_load_or_raise_model_file_error(state_file, tmp_path, data):
    doc = json.loads(state_file[0].read_text())
    section = doc["model"]
    key = data.draw(st.sampled_from(sorted(section)))
    junk = st.recursive(
        st.none() | st.booleans() | st.integers(-5, 10**6) | st.floats() | st.text(max_size=5),
        lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner),
        max_leaves=10,
    )
    section[key] = data.draw(junk)
    p = tmp_path / "fuzz.json"
    p.write_text(json.dumps(doc))
    try:
        model = load_model(p)
    except ModelFileError:
        return
    assert np.all(np.isfinite(model.coef_))  # what loads is usable


# ------------------------------------------------------------------- exporters
def _hostile_model(tmp_path, state_file):
    model = copy.deepcopy(state_file[2])
    model.state_names_ = [PRINTABLE_HOSTILE, "b}$#%&_^~"]  # what a Python caller can set
    model.input_names_ = ["\\write18{rm -rf /}"]
    model.output_names_ = ["y; import sys; sys.exit(3)"]
    return model


def test_a_name_no_file_could_hold_is_refused_before_any_export(state_file):
    """A line break or a control character in a name set from Python: the system that
    every export takes refuses to be built, naming the name, as a model file would."""
    model = copy.deepcopy(state_file[2])
    model.state_names_ = [HOSTILE, "b"]
    with pytest.raises(ModelFileError, match=r"state_names\[0\]' must be a printable string"):
        export_equations(model, "python")
    model.state_names_ = ["a", "b"]
    model.output_names_ = ["y\r\nimport sys; sys.exit(3)"]
    with pytest.raises(ModelFileError, match=r"output_names\[0\]' must be a printable string"):
        export_equations(model, "latex")


def test_python_export_of_hostile_names_imports_as_the_same_functions(state_file, tmp_path):
    model = _hostile_model(tmp_path, state_file)
    code = export_equations(model, "python")
    mod_path = tmp_path / "exported.py"
    mod_path.write_text(code)
    spec = importlib.util.spec_from_file_location("exported", mod_path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # a name that broke out of its comment would run here
    x, u = np.array([0.3, -0.2]), np.array([0.5])
    np.testing.assert_allclose(mod.f(0.0, x, u), model.f(0.0, x, u), rtol=1e-12)
    np.testing.assert_allclose(mod.g(0.0, x, u), model.g(0.0, x, u), rtol=1e-12)
    assert "pwned" not in code.split("#")[0]  # names only after '#', as repr literals
    for line in code.splitlines():
        if "#" in line:
            assert "import" not in line.split("#")[0] or line.startswith("import numpy")


def test_latex_export_escapes_every_special_character(state_file, tmp_path):
    model = _hostile_model(tmp_path, state_file)
    tex = export_equations(model, "latex")
    assert "\\input" not in tex and "\\write18" not in tex
    assert "\\textbackslash{}input\\{/etc/passwd\\}" in tex
    assert "b\\}\\$\\#\\%\\&\\_\\textasciicircum{}\\textasciitilde{}" in tex


def test_terminal_output_drops_control_characters(state_file, tmp_path):
    assert printable("a\x1b[31mb\u202ec\nd\te") == "a?[31mb?c\nd\te"
    path = _tamper(state_file[0], tmp_path, lambda m: None, "ok.json")
    doc = json.loads(path.read_text())
    doc["diagnostics"]["note"] = "\x1b]0;owned\x07"
    path.write_text(json.dumps(doc))
    proc = run("equations", path)
    assert proc.returncode == 0 and "\x1b" not in proc.stdout


# -------------------------------------------------------- parameters and budgets
@pytest.mark.parametrize("degrees", ["12", (1.5,), (True, 3), [1, "3"], 3.0])
def test_degrees_are_never_coerced(degrees):
    with pytest.raises(ValueError, match="degrees must be"):
        MonomialLibrary(degrees=degrees).build(2)


def test_a_basis_beyond_the_budget_is_refused_with_its_numbers():
    t0 = time.perf_counter()
    with pytest.raises(DataError, match=r"3,478,761 basis columns; the limit is 20,000"):
        MonomialLibrary(degrees=(50,)).build(6)
    assert time.perf_counter() - t0 < 1


def test_bad_chunk_sizes_are_refused():
    x = np.random.default_rng(0).normal(size=(200, 2))
    for bad in (-1, 0, 2.5, "100"):
        with pytest.raises(DataError, match="chunk_size must be an integer of at least 1"):
            TaylorModel(degrees=(1,)).fit(x, x_dot=x, chunk_size=bad)
    with pytest.raises(DataError, match="LeastSquares.chunk_size"):
        TaylorModel(degrees=(1,), solver=LeastSquares(chunk_size=-1)).fit(x, x_dot=x)


def test_callables_refuse_a_missing_or_wrong_input(state_file):
    model = state_file[2]
    with pytest.raises(DataError, match="has 1 input"):
        model.f(0.0, np.zeros(2))
    with pytest.raises(DataError, match="u must hold 1 input"):
        model.f(0.0, np.zeros(2), np.zeros(3))
    with pytest.raises(DataError, match="one state vector of 2"):
        model.g(0.0, np.zeros(3), np.zeros(1))


def test_huge_coefficients_end_the_simulation_at_once(state_file, tmp_path):
    big = _tamper(
        state_file[0], tmp_path, lambda m: m.update(coef=[[1e308] * len(r) for r in m["coef"]])
    )
    t0 = time.perf_counter()
    proc = run("validate", big, state_file[1], "-t", "t", "--report", tmp_path / "r.html")
    assert time.perf_counter() - t0 < 60  # was 152 s: millions of evaluations of an inf
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert "not finite" in proc.stdout
    assert (tmp_path / "r.html").stat().st_size > 10_000  # the report is still written


# ------------------------------------------------------------------ exit codes
def test_exit_codes_are_as_documented(state_file, tmp_path):
    path, data, _ = state_file
    assert run("equations", path).returncode == 0
    assert run("--version").returncode == 0
    usage = run("fit")  # missing arguments: click's usage error
    assert usage.returncode == 2 and "Usage" in usage.stderr
    user = run("equations", tmp_path / "missing.json")
    assert user.returncode == 2 and user.stderr.startswith("error: model file not found")
    assert len(user.stderr.strip().splitlines()) == 1
    same = run("fit", data, "-x", "a,b", "-u", "u", "-t", "t", "-o", data)
    assert same.returncode == 2 and "it is the input file" in same.stderr
    assert data.read_text().startswith("t,a,b,u")  # the data survived
    demo = tmp_path / "demo.txt"
    demo.write_text("keep")
    refused = run("demo", "--out", demo)
    assert refused.returncode == 2 and "not a folder" in refused.stderr
    assert demo.read_text() == "keep"
    fast = _tamper(path, tmp_path, lambda m: m.update(coef=[[50.0] * len(r) for r in m["coef"]]))
    diverged = run("simulate", fast, data, "-t", "t", "-o", tmp_path / "sim.csv")
    assert diverged.returncode == 1 and "stopped early" in diverged.stderr
    assert (tmp_path / "sim.csv").exists()  # what was simulated is still written
