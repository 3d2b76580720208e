"""Branches on learned directions (`BranchedStructure`): exact gradients, files, equations."""

import numpy as np
import pytest

import taylorid as ti
from taylorid import DataError
from taylorid.dynamics import simulate_windows
from taylorid.dynamics._branches import BRANCH_KINDS, BranchedStructure, add_branches
from taylorid.dynamics._kernels import kernel_applies, use_kernel
from taylorid.dynamics._structures import StateSpaceStructure
from taylorid.latent._init import state_space_bases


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


@pytest.mark.parametrize("continuous", [False, True], ids=["discrete", "continuous"])
@pytest.mark.parametrize("kinds", [("tanh", "tanh"), ("abs_times", "sin", "cos")], ids=str)
def test_the_sensitivities_are_exact(kinds, continuous):
    form, theta, x0, u = _branched(kinds, continuous)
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
    # the state Jacobian the linearisation uses, against central differences
    fx = form.jacobians(x0, u[:, 0], theta)[0]
    for j in range(form.n):
        e = np.zeros(form.n)
        e[j] = 1e-6
        col = (form.rate(x0 + e, u[:, 0], theta) - form.rate(x0 - e, u[:, 0], theta)) / 2e-6
        np.testing.assert_allclose(fx[:, :, j], col, atol=1e-7)


@pytest.mark.parametrize("continuous", [False, True], ids=["discrete", "continuous"])
def test_the_compiled_kernel_gives_the_numpy_jacobian(continuous, kernels_agree):
    kernels_agree(*_branched(("tanh",) * 3, continuous, seed=1))
    assert not kernel_applies(_branched(("abs",), continuous)[0])  # only tanh is compiled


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


def test_a_branched_model_is_saved_read_and_exported(branched_model, tmp_path):
    model, u, y = branched_model
    assert isinstance(model.form_, BranchedStructure)
    path = tmp_path / "b.json"
    ti.save_model(model, path)
    back = ti.load_model(path)
    np.testing.assert_array_equal(
        back.predict(u[:300], y[:300], init_window=10),
        model.predict(u[:300], y[:300], init_window=10),
    )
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
    with pytest.raises(DataError, match="state form"):
        ti.TaylorIOModel(structure="lagged", branches=("tanh",)).fit(np.zeros(100), np.ones(100))
    assert set(BRANCH_KINDS) <= set(ti.list_term_kinds())
