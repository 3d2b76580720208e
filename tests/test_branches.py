"""Branches on learned directions (`BranchedStructure`): exact gradients, files, equations."""

import numpy as np
import pytest

import taylorid as ti
from taylorid import DataError, MonomialLibrary
from taylorid.dynamics import simulate_windows
from taylorid.latent._taylor import state_space_bases
from taylorid.simulation._kernels import kernel_applies, use_kernel
from taylorid.structures import (
    BRANCH_KINDS,
    BranchedLaggedStructure,
    BranchedStructure,
    LaggedStructure,
    StateSpaceStructure,
    add_branches,
)


def _branched(kinds, continuous, seed=0, scale=0.02):
    rng = np.random.default_rng(seed)
    n, m, p = 3, 1, 2
    lib_f, lib_g = state_space_bases(n, m, (2,), True, (), True, False)
    F = scale * rng.normal(size=(n, lib_f.n_output_features_))
    F[:, 1 : n + 1] += 0.8 * np.eye(n) if not continuous else -np.eye(n)
    G = rng.normal(size=(p, lib_g.n_output_features_))
    ones = np.ones_like
    base = StateSpaceStructure(n, m, p, lib_f, lib_g, F, G, ones(F, bool), ones(G, bool),
                               continuous=continuous, dt=0.1, substeps=2)  # fmt: skip
    form, theta = add_branches(base, base.pack(F, G), kinds, rng.normal(size=(n + m, len(kinds))))
    theta = theta + 0.02 * rng.normal(size=theta.shape)
    x0, u = 0.3 * rng.normal(size=(4, n)), 0.3 * rng.normal(size=(4, 25, m))
    return form, theta, x0, u


def _lagged_branched(kinds, feedthrough, seed=0):
    """A 2-output lagged form (lags 2, 2) with branches over its regressors."""
    rng = np.random.default_rng(seed)
    na, nb, m, p = 2, 2, 1, 2
    lib = MonomialLibrary((1, 2)).build(na * p + nb * m)
    Theta = 0.05 * rng.normal(size=(p, lib.n_output_features_))
    Theta[:, :p] += 0.6 * np.eye(p)
    base = LaggedStructure(na, nb, m, p, lib, Theta, Theta != 0, feedthrough=feedthrough)
    V = rng.normal(size=(lib.n_features_in_, len(kinds)))
    form, theta = add_branches(base, base.pack(Theta), kinds, V, W=0.1, b=0.1 * np.ones(len(kinds)))
    x0, u = 0.3 * rng.normal(size=(4, form.n)), 0.3 * rng.normal(size=(4, 25, m))
    return form, theta, x0, u


def _check_exact(form, theta, x0, u):
    """Window sensitivities against central differences (1e-6), and the one-step state
    and input Jacobians against differences of ``rate`` (1e-7)."""
    with use_kernel("numpy"):
        y, dy, _ = simulate_windows(form, theta, x0, u, sensitivities=True)
        fd = np.empty_like(dy)
        for i in range(len(theta)):
            e = np.zeros_like(theta)
            e[i] = 1e-6
            hi = simulate_windows(form, theta + e, x0, u)[0]
            fd[..., i] = (hi - simulate_windows(form, theta - e, x0, u)[0]) / 2e-6
    assert np.all(np.isfinite(y))
    assert np.abs(fd - dy).max() < 1e-6 * np.abs(dy).max()
    # the Jacobians the linearisation uses, against central differences
    fx, fu = form.jacobians(x0, u[:, 0], theta)[:2]
    for j, (jac, at) in enumerate([(fx, "x")] * form.n + [(fu, "u")] * form.m):
        k = j if at == "x" else j - form.n
        e = np.zeros(form.n if at == "x" else form.m)
        e[k] = 1e-6
        args = (lambda d: (x0 + d, u[:, 0])) if at == "x" else (lambda d: (x0, u[:, 0] + d))
        col = (form.rate(*args(e), theta) - form.rate(*args(-e), theta)) / 2e-6
        np.testing.assert_allclose(jac[:, :, k], col, atol=1e-7)


@pytest.mark.parametrize("continuous", [False, True], ids=["discrete", "continuous"])
@pytest.mark.parametrize(
    "kinds", [("tanh", "tanh"), ("abs_times", "sin", "cos"), ("softplus", "tanh")], ids=str
)
def test_the_sensitivities_are_exact(kinds, continuous):
    _check_exact(*_branched(kinds, continuous))


@pytest.mark.parametrize("feedthrough", [False, True], ids=["lagged", "lagged-feedthrough"])
@pytest.mark.parametrize("kinds", [("tanh", "tanh"), ("abs_times", "sin"), ("softplus",)], ids=str)
def test_lagged_branches_have_exact_sensitivities(kinds, feedthrough):
    form, theta, x0, u = _lagged_branched(kinds, feedthrough)
    assert isinstance(form, BranchedLaggedStructure) and form.n_params == len(theta)
    _check_exact(form, theta, x0, u)
    # zero weights leave the lagged form it extends
    Theta, (W, V, b) = form.unpack(theta), form.branches(theta)
    plain = LaggedStructure(form.na, form.nb, form.m, form.p, form.lib, Theta, form.free,
                            feedthrough=feedthrough)  # fmt: skip
    np.testing.assert_allclose(  # to rounding: the plain form may run in the compiled kernel
        simulate_windows(form, form.pack(Theta, (0 * W, V, b)), x0, u)[0],
        simulate_windows(plain, plain.pack(Theta), x0, u)[0],
        rtol=1e-12,
        atol=1e-14,
    )


@pytest.mark.parametrize("continuous", [False, True], ids=["discrete", "continuous"])
def test_the_compiled_kernel_gives_the_numpy_jacobian(continuous, kernels_agree):
    kernels_agree(*_branched(("tanh",) * 3, continuous, seed=1))
    kernels_agree(*_branched(("softplus", "tanh", "softplus"), continuous, seed=3))
    assert not kernel_applies(_branched(("abs",), continuous)[0])  # tanh, softplus compiled


@pytest.mark.parametrize("feedthrough", [False, True], ids=["lagged", "lagged-feedthrough"])
def test_the_compiled_kernel_gives_the_numpy_jacobian_of_the_lagged_form(
    feedthrough, kernels_agree
):
    form, theta, x0, u = _lagged_branched(("tanh",) * 3, feedthrough, seed=2)
    kernels_agree(form, theta, x0, u)  # with branches
    Theta = form.unpack(theta)
    plain = LaggedStructure(form.na, form.nb, form.m, form.p, form.lib, Theta, form.free,
                            feedthrough=feedthrough)  # fmt: skip
    kernels_agree(plain, plain.pack(Theta), x0, u)  # and without
    kernels_agree(*_lagged_branched(("softplus", "tanh"), feedthrough, seed=4))
    assert not kernel_applies(_lagged_branched(("abs",), feedthrough)[0])  # tanh, softplus


def test_zero_weights_leave_the_model_it_extends():
    form, theta, x0, u = _branched(("tanh", "abs"), False)
    F, G = form.unpack(theta)
    W, V, b = form.branches(theta)
    plain = form.pack(F, G, (0 * W, V, b))
    base = StateSpaceStructure(form.n, form.m, form.p, form.lib_f, form.lib_g, form.F0,
                               form.G0, form.free_f, form.free_g)  # fmt: skip
    np.testing.assert_allclose(  # to rounding: the base may run in the compiled kernel
        simulate_windows(form, plain, x0, u)[0],
        simulate_windows(base, base.pack(F, G), x0, u)[0],
        rtol=1e-12,
        atol=1e-14,
    )


@pytest.fixture(scope="module")
def branched_model(duffing_map):
    u = 0.3 * np.random.default_rng(1).normal(size=1500)
    y = duffing_map(u)
    model = ti.TaylorIOModel(n_states=2, degrees=(1,), max_iter=5).fit(u, y)
    name = "linear + 3 tanh branches"
    assert name in model.candidates_, list(model.candidates_)
    return model.candidates_[name], u, y


def _read_back_predicts_alike(model, path, u, y):
    """Save ``model`` to ``path``, read it back, check it predicts ``u``, ``y`` to the bit."""
    ti.save_model(model, path)
    back = ti.load_model(path)
    np.testing.assert_array_equal(
        back.predict(u, y, init_window=10), model.predict(u, y, init_window=10)
    )
    return back


def test_a_branched_model_is_saved_read_and_exported(branched_model, tmp_path):
    model, u, y = branched_model
    assert isinstance(model.form_, BranchedStructure)
    _read_back_predicts_alike(model, tmp_path / "b.json", u[:300], y[:300])
    text = model.equations()
    assert "h1 = tanh(" in text and " h3[k]" in text
    assert "h_{1} &= \\tanh(" in model.system_.equations("latex")
    ns: dict = {}
    exec(model.system_.equations("python"), ns)  # our own export
    x, uu = np.array([0.2, -0.1]), np.array([0.3])
    np.testing.assert_allclose(ns["f"](0, x, uu), model.system_.f(0, x, uu), rtol=1e-12)
    assert "tanh(" in model.system_.equations("c")
    # the system's own dict round-trips the branches too
    again = ti.TaylorSystem.from_dict(model.system_.to_dict())
    np.testing.assert_allclose(again.f(0, x, uu), model.system_.f(0, x, uu), rtol=1e-12)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda b: b.update(kinds=["sign", "tanh", "tanh"]), "model.branches.kinds[0]"),
        (lambda b: b.update(kinds=[]), "model.branches.kinds"),
        (lambda b: b.update(W=[[1.0]]), "model.branches.W"),
        (lambda b: b.update(b=["x", 0, 0]), "model.branches.b"),
        (lambda b: b.update(V=b["V"][:1]), "model.branches.V"),
    ],
)
def test_tampered_branches_are_refused_naming_the_field(
    branched_model, tmp_path, change, field, refused_after
):
    refused_after(branched_model[0], tmp_path / "b.json", "branches", change, field)


def test_branch_options_are_refused_at_once():
    with pytest.raises(DataError, match="a sign has no derivative"):
        ti.TaylorIOModel(branches=("sign",)).fit(np.zeros(100), np.ones(100))
    with pytest.raises(DataError, match="must be one of"):
        ti.TaylorIOModel(structure="lagged", branches=("relu",)).fit(np.zeros(100), np.ones(100))
    assert set(BRANCH_KINDS) <= set(ti.list_term_kinds())


@pytest.fixture(scope="module")
def lagged_branched_model(friction_mass):
    u, y = friction_mass(3000, 1, dt=0.05)
    model = ti.TaylorIOModel(structure="lagged", lags=(2, 2), degrees=(1,), max_iter=5)
    model.fit(u[:2000], y[:2000])
    name = "taylor + 3 tanh branches"  # degrees (1,): the lagged "taylor" is linear
    assert name in model.candidates_, list(model.candidates_)
    return model.candidates_[name], u[2000:], y[2000:]


def test_a_lagged_branched_model_is_saved_read_and_exported(lagged_branched_model, tmp_path):
    model, u, y = lagged_branched_model
    assert isinstance(model.form_, BranchedLaggedStructure)
    back = _read_back_predicts_alike(model, tmp_path / "lb.json", u, y)
    assert back.form_.branch_kinds == ("tanh",) * 3
    text = model.equations()
    rate = text.splitlines()[2]  # the second branch starts along y[k-1] - y[k-2]
    assert rate.startswith("h2 = tanh(") and "y~[k-2]" in rate and " h3" in text
    assert "h_{1} &= \\tanh(" in model.system_.equations("latex")
    ns: dict = {}
    exec(model.system_.equations("python"), ns)  # our own export
    x, uu = np.array([0.2, -0.1, 0.4]), np.array([0.3])
    np.testing.assert_allclose(ns["g"](0, x, uu), model.system_.g(0, x, uu), rtol=1e-12)
    np.testing.assert_allclose(ns["f"](0, x, uu), model.system_.f(0, x, uu), rtol=1e-12)
    assert "double h[3];" in model.system_.equations("c")
    again = ti.TaylorSystem.from_dict(model.system_.to_dict())
    np.testing.assert_allclose(again.g(0, x, uu), model.system_.g(0, x, uu), rtol=1e-12)
    # the linearisation carries the branches' slopes: against central differences of g
    lin, e = model.system_.linearize(x, uu), 1e-6
    g = model.system_.g
    C = np.column_stack([(g(0, x + d, uu) - g(0, x - d, uu)) / 2e-6 for d in e * np.eye(3)])
    np.testing.assert_allclose(lin.C, C, rtol=1e-6, atol=1e-9)
    D = (g(0, x, uu + e) - g(0, x, uu - e)) / 2e-6
    np.testing.assert_allclose(lin.D[:, 0], D, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda b: b.update(W=[[1.0, 2.0, 3.0]] * 3), "model.branches.W"),
        (lambda b: b.update(V=b["V"][:3]), "model.branches.V"),
        (lambda b: b.update(kinds=["tanh", "relu", "tanh"]), "model.branches.kinds[1]"),
    ],
)
def test_a_tampered_lagged_branch_is_refused_naming_the_field(
    lagged_branched_model, tmp_path, change, field, refused_after
):
    refused_after(lagged_branched_model[0], tmp_path / "lb.json", "branches", change, field)


def test_a_lagged_file_with_a_hysteresis_is_refused(lagged_branched_model, tmp_path):
    import json

    path = tmp_path / "lh.json"
    ti.save_model(lagged_branched_model[0], path)
    doc = json.loads(path.read_text())
    doc["model"]["system"]["structure"]["hysteresis"] = {"c": [0.0] * 4, "beta": 1.0, "gamma": 0.0}
    path.write_text(json.dumps(doc))
    with pytest.raises(
        ti.ModelFileError, match="field 'model.system.structure.hysteresis'.*lagged form"
    ):
        ti.load_model(path)
