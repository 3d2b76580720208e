"""What an engineer does with an input-output model: predict k steps, linearise, deploy in C."""

import ctypes
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

import taylorid as ti


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "taylorid.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture(scope="module")
def io_model(tmp_path_factory, duffing_map):
    d = tmp_path_factory.mktemp("eng")
    rng = np.random.default_rng(11)
    u = 0.3 * rng.normal(size=3000)
    y = duffing_map(u)
    model = ti.TaylorIOModel(n_states=2, degrees=(1, 3), max_iter=30).fit(u[:2000], y[:2000])
    path = d / "io.json"
    ti.save_model(model, path)
    val = d / "val.csv"
    rows = np.column_stack([u[2000:], y[2000:]])
    val.write_text("u,y\n" + "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in rows) + "\n")
    return model, path, val, u, y


def test_k_step_prediction_lies_between_one_step_and_the_free_run(io_model):
    model, _, _, u, y = io_model
    rng = np.random.default_rng(12)
    noisy = y + 0.02 * np.std(y) * rng.normal(size=len(y))
    errors = {}
    for h in (1, 10):
        yhat = model.predict(u[2000:], noisy[2000:], horizon=h)
        errors[h] = ti.metrics.nrmse(y[2020:, None], yhat[20:])[0]
    # a model this good predicts about as well as it simulates, at every horizon
    assert errors[1] < 0.05 and errors[10] < 0.05
    # a horizon beyond the record uses no measurement after the init window: the free run
    w = model.min_init_window
    free = model.predict(u[2000:], noisy[2000:], init_window=w)
    np.testing.assert_allclose(
        model.predict(u[2000:], noisy[2000:], init_window=w, horizon=10_000), free, atol=1e-9
    )
    with pytest.raises(ti.DataError, match="horizon must be a whole number"):
        model.predict(u[2000:], y[2000:], horizon=0)
    with pytest.raises(ti.DataError, match="needs the measured outputs"):
        model.predict(u[2000:], horizon=3)


def test_k_step_prediction_of_the_lagged_form_uses_the_measured_window(duffing_map):
    rng = np.random.default_rng(13)
    u = 0.3 * rng.normal(size=2500)
    y = duffing_map(u)
    model = ti.TaylorIOModel(structure="lagged", lags=(2, 2), max_iter=10).fit(u[:2000], y[:2000])
    one = model.predict(u[2000:], y[2000:], horizon=1)
    # horizon 1 is the one-step map on the measured lags
    windows = model.form_.lag_states(model._scale_u(u[2000:, None]), model._scale_y(y[2000:, None]))
    direct = model.system_.unscale_y(
        model.form_.output(windows[5:], model._scale_u(u[2005:, None]), model.theta_)
    )
    np.testing.assert_allclose(one[5:], direct, atol=1e-12)


def test_predict_with_a_horizon_from_the_command_line(io_model, tmp_path):
    _, path, val, _, y = io_model
    out = tmp_path / "p.csv"
    proc = run("predict", path, val, "--horizon", 5, "-o", out)
    assert proc.returncode == 0, proc.stderr
    yhat = np.loadtxt(out, delimiter=",", skiprows=1)
    assert ti.metrics.nrmse(y[2020:, None], yhat[20:, None])[0] < 0.05
    bad = run("predict", path, val, "--horizon", 0, "-o", out)
    assert bad.returncode == 2 and "horizon must be a whole number" in bad.stderr


def test_linearize_from_the_command_line(io_model):
    _, path, _, _, _ = io_model
    proc = run("linearize", path, "--json")
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    poles = np.array(d["poles"]["real"]) + 1j * np.array(d["poles"]["imag"])
    np.testing.assert_allclose(np.sort_complex(poles), [0.8 - 0.3j, 0.8 + 0.3j], atol=2e-2)
    assert d["dt"] == 1.0 and len(d["damping"]) == 2 and all(0 < z < 1 for z in d["damping"])
    text = run("linearize", path).stdout
    assert "A =" in text and "continuous equivalents" in text
    bad = run("linearize", path, "--at", "1,2,3")
    assert bad.returncode == 2 and "--at takes 2 number(s) separated by commas, got 3" in bad.stderr


@pytest.mark.parametrize("which", ["measured", "latent"])
def test_the_c_header_compiles_and_agrees_with_python(which, io_model, duffing, tmp_path):
    if which == "latent":
        model = io_model[0]
    else:
        _, data = duffing
        model = ti.TaylorModel(degrees=(1, 3), extra_terms=[ti.Term("tanh", 1, 0.5)])
        model.fit(data.x, data.u, x_dot=data.x_dot, y=data.x[:, :1] ** 2)
    system = model.system_
    assert shutil.which("cc"), (
        "the C export test needs the system C compiler (.ci/run installs gcc)"
    )
    so, vec = _compile(system.equations("c"), tmp_path)
    rng = np.random.default_rng(14)
    n, m, p = system.n_states, system.n_inputs, system.n_outputs
    for _ in range(20):
        x, u = rng.normal(size=n), rng.normal(size=m)
        fo, go = np.zeros(n), np.zeros(p)
        args = [a.ctypes.data_as(vec) for a in (x, u)]
        so.f(*args, fo.ctypes.data_as(vec))
        so.g(*args, go.ctypes.data_as(vec))
        np.testing.assert_allclose(fo, system.f(0, x, u), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(go, system.g(0, x, u), rtol=1e-12, atol=1e-12)


def test_c_names_are_escaped_literals():
    from taylorid.dynamics._equations import c_string

    assert c_string('a"b\\c*/\n') == '"a\\042b\\134c*/\\012"'


_WRAP = (
    '#include "taylorid_model.h"\n'
    "void f(const double *x, const double *u, double *o) { taylorid_f(x, u, o); }\n"
    "void g(const double *x, const double *u, double *o) { taylorid_g(x, u, o); }\n"
)


def _shared_library(header: str, source: str, tmp_path):
    """``header`` as taylorid_model.h and ``source`` compiled with every warning an error."""
    (tmp_path / "taylorid_model.h").write_text(header)
    (tmp_path / "wrap.c").write_text(source)
    lib = tmp_path / "libmodel.so"
    cc = subprocess.run(
        ["cc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-shared",
         "-fPIC", "-o", str(lib), str(tmp_path / "wrap.c"), "-lm"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert cc.returncode == 0, cc.stderr
    return ctypes.CDLL(str(lib)), ctypes.POINTER(ctypes.c_double)


def _compile(header: str, tmp_path):
    so, vec = _shared_library(header, _WRAP, tmp_path)
    for fn in (so.f, so.g):
        fn.argtypes, fn.restype = [vec, vec, vec], None
    return so, vec


@pytest.mark.parametrize("feedthrough", [True, False])
def test_the_lagged_form_exports_to_python_and_c(feedthrough, duffing_map, tmp_path):
    rng = np.random.default_rng(15)
    u = 0.3 * rng.normal(size=1500)
    model = ti.TaylorIOModel(
        structure="lagged", lags=(2, 3), feedthrough=feedthrough, max_iter=5
    ).fit(u, duffing_map(u))
    system = model.system_
    namespace: dict = {}
    exec(compile(system.equations("python"), "lagged.py", "exec"), namespace)  # our own export
    so, vec = _compile(system.equations("c"), tmp_path)
    assert system.equations("latex").startswith("\\begin{aligned}")
    for _ in range(10):
        x, uk = rng.normal(size=system.n_states), rng.normal(size=system.n_inputs)
        np.testing.assert_allclose(namespace["f"](0, x, uk), system.f(0, x, uk), atol=1e-12)
        np.testing.assert_allclose(namespace["g"](0, x, uk), system.g(0, x, uk), atol=1e-12)
        fo, go = np.zeros(system.n_states), np.zeros(system.n_outputs)
        args = [a.ctypes.data_as(vec) for a in (x, uk)]
        so.f(*args, fo.ctypes.data_as(vec))
        so.g(*args, go.ctypes.data_as(vec))
        np.testing.assert_allclose(fo, system.f(0, x, uk), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(go, system.g(0, x, uk), rtol=1e-12, atol=1e-12)


@pytest.mark.filterwarnings("ignore::UserWarning")  # a short fit, refined 5 iterations
def test_a_softplus_branch_exports_to_python_c_and_latex_and_reads_back(duffing_map, tmp_path):
    # a hinge, the smooth clip of a saturation: its C form must not overflow where the
    # exponential would (the argument 800 below)
    u = 0.3 * np.random.default_rng(3).normal(size=1500)
    fit = ti.TaylorIOModel(n_states=2, degrees=(1,), branches=("softplus",), max_iter=5)
    fit.fit(u, duffing_map(u))
    model = fit.candidates_["linear + 1 softplus branch"]
    system = model.system_
    assert "\\operatorname{softplus}(" in system.equations("latex")
    namespace: dict = {}
    exec(compile(system.equations("python"), "softplus.py", "exec"), namespace)
    so, vec = _compile(system.equations("c"), tmp_path)
    v = model.form_.branches(model.theta_)[1][:2, 0]  # the direction's weights of the states
    far = np.r_[800.0 * v / (v @ v), 0.0]  # a state where the argument is about 800
    for z in [*np.random.default_rng(5).normal(size=(5, 3)), far]:
        x, uk = z[:2].copy(), z[2:].copy()
        want = system.f(0, x, uk)
        assert np.all(np.isfinite(want))
        np.testing.assert_allclose(namespace["f"](0, x, uk), want, rtol=1e-12, atol=1e-12)
        fo = np.zeros(2)
        so.f(x.ctypes.data_as(vec), uk.ctypes.data_as(vec), fo.ctypes.data_as(vec))
        np.testing.assert_allclose(fo, want, rtol=1e-12, atol=1e-12)
    ti.save_model(model, tmp_path / "s.json")
    back = ti.load_model(tmp_path / "s.json")
    np.testing.assert_array_equal(back.predict(u, duffing_map(u)), model.predict(u, duffing_map(u)))


_OBSERVER_HARNESS = """#include "taylorid_model.h"
void run(int K, const double *u, const double *y, const double *x0, double *yhat)
{
    taylorid_observer o;
    int k;
    taylorid_observer_start(&o, x0);
    for (k = 0; k < K; ++k) {
        taylorid_observer_output(&o, u + k * TAYLORID_N_INPUTS, yhat + k * TAYLORID_N_OUTPUTS);
        taylorid_observer_update(&o, u + k * TAYLORID_N_INPUTS, y + k * TAYLORID_N_OUTPUTS);
        taylorid_observer_predict(&o, u + k * TAYLORID_N_INPUTS);
    }
}
"""


@pytest.fixture(scope="module")
def observer_models(io_model, duffing_map):
    """The fixture's discrete Taylor model, a continuous-time one, and one with abs and
    softplus branches and a hysteresis state (every function the complex step must
    continue)."""
    model, _, _, u, y = io_model
    rng = np.random.default_rng(4)
    v = 0.3 * rng.normal(size=800)
    w = duffing_map(v)
    cont = ti.TaylorIOModel(
        n_states=2, degrees=(1, 3), time="continuous", max_iter=3, prune=False
    ).fit(v, w, dt=0.5)
    hyst = ti.TaylorIOModel(
        n_states=2,
        degrees=(1,),
        branches=("tanh", "abs", "softplus"),
        hysteresis=True,
        max_iter=3,
        prune=False,
    ).fit(v, w)
    hyst = next(m for name, m in hyst.candidates_.items() if "hysteresis" in name)
    return {
        "discrete": (model, u[2000:], y[2000:]),
        "continuous": (cont, v, w),
        "hysteresis": (hyst, v, w),
    }


@pytest.mark.parametrize("which", ["discrete", "continuous", "hysteresis"])
def test_the_c_observer_starts_itself_and_matches_the_python_prediction(
    which, observer_models, tmp_path
):
    """The C header's extended Kalman filter, compiled with -Werror -pedantic: from the
    Python filter's start its one-step predictions are `predict`'s to 1e-12; from the
    rest state alone (a target with no estimate) within 1e-6 after 100 samples."""
    assert shutil.which("cc"), (
        "the C export test needs the system C compiler (.ci/run installs gcc)"
    )
    model, u, y = observer_models[which]
    so, vec = _shared_library(model.to_c(), _OBSERVER_HARNESS, tmp_path)
    so.run.argtypes, so.run.restype = [ctypes.c_int, vec, vec, vec, vec], None
    U = np.ascontiguousarray(np.reshape(u, (len(u), -1)), dtype=float)
    Y = np.ascontiguousarray(np.reshape(y, (len(y), -1)), dtype=float)
    w = model.min_init_window
    x0 = np.ascontiguousarray(model.initial_state(U, Y, w))
    expected = model.predict(U, Y, init_window=w, horizon=1)
    got = np.zeros_like(Y)
    so.run(
        len(Y),
        U.ctypes.data_as(vec),
        Y.ctypes.data_as(vec),
        x0.ctypes.data_as(vec),
        got.ctypes.data_as(vec),
    )
    scale = np.std(Y)
    assert np.max(np.abs(got - expected)) < 1e-12 * max(scale, 1.0)
    alone = np.zeros_like(Y)
    so.run(len(Y), U.ctypes.data_as(vec), Y.ctypes.data_as(vec), None, alone.ctypes.data_as(vec))
    assert np.max(np.abs(alone - expected)[100:]) < 1e-6 * scale
    header = model.to_c()
    assert "TAYLORID_N_STATES" in header and "taylorid_x_rest" in header
    assert "user's units" in header and "scaled latent state" in header
