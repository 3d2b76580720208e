"""The hysteresis state (`HystereticStructure`): exact gradients, the loop, fits, files, exports."""

import warnings

import numpy as np
import pytest

import taylorid as ti
from taylorid import DataError
from taylorid.dynamics import simulate_windows
from taylorid.latent._taylor import state_space_bases
from taylorid.simulation._kernels import use_kernel
from taylorid.structures import (
    HystereticStructure,
    StateSpaceStructure,
    add_branches,
    add_hysteresis,
)


def _hysteretic(continuous, branches, seed=0):
    rng = np.random.default_rng(seed)
    n, m, p = 2, 1, 2
    lib_f, lib_g = state_space_bases(n, m, (2, 3), True, (), True, False)
    F = 0.01 * rng.normal(size=(n, lib_f.n_output_features_))
    F[:, 1 : n + 1] += np.array([[0.8, 0.3], [-0.3, 0.8]]) if not continuous else -np.eye(n)
    G = rng.normal(size=(p, lib_g.n_output_features_))
    ones = np.ones_like
    base = StateSpaceStructure(n, m, p, lib_f, lib_g, F, G, ones(F, bool), ones(G, bool),
                               continuous=continuous, dt=0.1, substeps=2)  # fmt: skip
    theta = base.pack(F, G)
    if branches:
        base, theta = add_branches(base, theta, ("tanh",), rng.normal(size=(n + m, 1)),
                                   W=np.full((n, 1), 0.1))  # fmt: skip
    form, theta = add_hysteresis(base, theta, np.array([0.4, -0.3, 0.5]), 0.3, 0.7, -0.2)
    theta = theta + 0.01 * rng.normal(size=theta.shape)
    x0, u = 0.3 * rng.normal(size=(3, form.n)), 0.5 * rng.normal(size=(3, 40, m))
    return form, theta, x0, u


@pytest.mark.parametrize("branches", [False, True], ids=["plain", "branched"])
@pytest.mark.parametrize("continuous", [False, True], ids=["discrete", "continuous"])
def test_the_sensitivities_are_exact(continuous, branches):
    form, theta, x0, u = _hysteretic(continuous, branches)
    with use_kernel("numpy"):
        y, dy, _ = simulate_windows(form, theta, x0, u, sensitivities=True, wrt_x0=True)
        fd = np.empty_like(dy)
        for i in range(len(theta) + form.n):
            e = np.zeros(len(theta) + form.n)
            e[i] = 1e-6
            hi = simulate_windows(form, theta + e[: len(theta)], x0 + e[len(theta) :], u)[0]
            lo = simulate_windows(form, theta - e[: len(theta)], x0 - e[len(theta) :], u)[0]
            fd[..., i] = (hi - lo) / 2e-6
    assert np.all(np.isfinite(y))
    assert np.abs(fd - dy).max() < 1e-6 * np.abs(dy).max()
    fx, fu = form.jacobians(x0, u[:, 0], theta)[:2]  # what linearisation and the stress test read
    for j in range(form.n):
        e = np.zeros(form.n)
        e[j] = 1e-6
        col = (form.rate(x0 + e, u[:, 0], theta) - form.rate(x0 - e, u[:, 0], theta)) / 2e-6
        np.testing.assert_allclose(fx[:, :, j], col, atol=1e-7)
    col = (form.rate(x0, u[:, 0] + 1e-6, theta) - form.rate(x0, u[:, 0] - 1e-6, theta)) / 2e-6
    np.testing.assert_allclose(fu[:, :, 0], col, atol=1e-7)


@pytest.mark.parametrize("continuous", [False, True], ids=["discrete", "continuous"])
def test_the_compiled_kernel_gives_the_numpy_jacobian(continuous, kernels_agree):
    kernels_agree(*_hysteretic(continuous, True, seed=1))


def test_zero_coupling_leaves_the_model_it_extends():
    x0, u = _hysteretic(False, False)[2:]
    base = StateSpaceStructure(2, 1, 2, *state_space_bases(2, 1, (2, 3), True, (), True, False),
                               np.zeros((2, 20)), np.zeros((2, 4)), np.ones((2, 20), bool),
                               np.ones((2, 4), bool))  # fmt: skip
    rng = np.random.default_rng(3)
    th = 0.1 * rng.normal(size=base.n_params)
    form, hth = add_hysteresis(base, th, np.array([1.0, 0.0, 0.5]), weight=0.0)
    x0 = np.hstack([x0[:, :2], rng.normal(size=(3, 1))])  # any hysteresis state
    np.testing.assert_allclose(
        simulate_windows(form, hth, x0, u)[0],
        simulate_windows(base, th, x0[:, :2], u)[0],
        rtol=1e-12,
        atol=1e-14,
    )


def test_the_discrete_loop_is_the_exact_step_and_saturates_at_one_over_beta_plus_gamma():
    # a drive held at v: z' = v - (beta + gamma) v z from 0 is z*(1 - exp(-a k)), z* = 1 /
    # (beta + gamma), a = (beta + gamma) v; at a = 3 Euler's step would oscillate and diverge
    lib = ti.MonomialLibrary((1,)).build(2)
    F, G = np.array([[0.5, 0.0]]), np.array([[1.0, 0.0]])
    base = StateSpaceStructure(1, 1, 1, lib, lib, F, G, F != 0, G != 0)
    beta, gamma, v = 0.5, 0.25, 4.0
    form, theta = add_hysteresis(base, base.pack(F, G), np.array([0.0, 1.0]), 0.0, beta, gamma)
    assert isinstance(form, HystereticStructure)
    z0, zs = 1e-9, 1 / (beta + gamma)  # z > 0: sign(z) = 1 from the first step
    x0, u = np.array([[0.0, z0]]), np.full((1, 30, 1), v)
    _, _, X = simulate_windows(form, theta, x0, u, states=True)
    a, k = (beta + gamma) * v, np.arange(30)
    np.testing.assert_allclose(X[0, :, 1], zs + (z0 - zs) * np.exp(-a * k), rtol=1e-12, atol=1e-15)
    # unloading (v < 0 from z > 0) follows beta - gamma: the loop's other branch
    _, _, X = simulate_windows(form, theta, np.array([[0.0, 1.0]]), np.full((1, 30, 1), -v),
                               states=True)  # fmt: skip
    assert X[0, -1, 1] == pytest.approx(-1 / (beta + gamma), rel=1e-9)


@pytest.fixture(scope="module")
def hysteretic_model(bouc_wen):
    """The Bouc-Wen oscillator, two states and a linear basis: a hysteresis state is its
    missing piece. With it the held-out error fell from 0.098 to 0.027, later data's NRMSE
    from 0.30 to 0.19 (0.212 on another rounding path, below)."""
    u, y = bouc_wen(6000, 0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = ti.TaylorIOModel(n_states=2, degrees=(1,), branches=None).fit(u[:4000], y[:4000])
    return model, u, y


def _later(model, u, y):
    sim = model.predict(u[4000:], y[4000:], init_window=50)
    return float(ti.metrics.nrmse(y[4050:, None], sim[50:])[0])


def test_a_hysteresis_state_is_fitted_and_beats_the_linear_model(hysteretic_model):
    model, u, y = hysteretic_model
    name = "linear + hysteresis state"
    assert model.diagnostics_["selection"]["chosen"] == name
    errors = model.diagnostics_["selection"]["held_out_mse"]
    assert errors[name] < 0.5 * errors["linear"], errors
    # its refinement follows the rounding: two optima measured, later NRMSE 0.19 and 0.212
    # against the linear model's 0.301 (the second with one BLAS thread, as `make test` runs)
    assert _later(model, u, y) < 0.75 * _later(model.candidates_["linear"], u, y)
    assert model.n_states_ == 3 and isinstance(model.form_, HystereticStructure)
    assert model.diagnostics_["stress_test"]["passed"]


def test_a_hysteretic_model_is_saved_read_and_exported(hysteretic_model, tmp_path):
    model, u, y = hysteretic_model
    path = tmp_path / "h.json"
    ti.save_model(model, path)
    back = ti.load_model(path)
    x0 = model.initial_state(u[:300], y[:300], 20)
    np.testing.assert_allclose(  # beta and gamma in the file, (p, q) in theta: to rounding
        back.simulate(u[:300], x0=x0).y,
        model.simulate(u[:300], x0=x0).y,
        rtol=1e-9,
        atol=1e-12 * np.abs(y).max(),
    )
    # each model estimates its own initial state, by an iteration that stops at its
    # tolerance: the rounding of (p, q) moves that state by more (2.8e-9 measured)
    np.testing.assert_allclose(
        back.predict(u[:300], y[:300], init_window=20),
        model.predict(u[:300], y[:300], init_window=20),
        rtol=1e-6,
        atol=1e-12 * np.abs(y).max(),
    )
    text = model.equations()
    assert "eta = (1 - exp(-a)) / a (v - a x3[k])" in text and "a = " in text, text
    assert "\\eta &= " in model.system_.equations("latex")
    ns: dict = {}
    exec(model.system_.equations("python"), ns)  # our own export
    x, uu = np.array([0.2, -0.1, 0.3]), np.array([10.0])
    np.testing.assert_allclose(ns["f"](0, x, uu), model.system_.f(0, x, uu), rtol=1e-12)
    assert "double eta = " in model.system_.equations("c")
    again = ti.TaylorSystem.from_dict(model.system_.to_dict())
    np.testing.assert_allclose(again.f(0, x, uu), model.system_.f(0, x, uu), rtol=1e-12)
    lin = model.system_.linearize(x0=np.zeros(3))  # exact Jacobians, the loop's row too
    assert lin.A.shape == (3, 3) and np.all(np.isfinite(lin.A)) and lin.A[2, :2].any()


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda h: h.update(beta="x"), "model.hysteresis.beta"),
        (lambda h: h.update(gamma=float("inf")), "model.hysteresis.gamma"),
        (lambda h: h.update(c=h["c"][:2]), "model.hysteresis.c"),
        (lambda h: h.update(beta=abs(h["gamma"]) / 2), "model.hysteresis.beta"),
        (lambda h: h.update(shape=[0.0, float("nan")]), "model.hysteresis.shape"),
        (lambda h: h.update(shape=[0.0]), "model.hysteresis.shape"),
    ],
)
def test_a_tampered_hysteresis_is_refused_naming_the_field(
    hysteretic_model, tmp_path, change, field, refused_after
):
    refused_after(hysteretic_model[0], tmp_path / "h.json", "hysteresis", change, field)


def test_hysteresis_options_are_refused_at_once():
    with pytest.raises(DataError, match="hysteresis must be"):
        ti.TaylorIOModel(hysteresis="yes").fit(np.zeros(100), np.ones(100))
    with pytest.raises(DataError, match="state form"):
        ti.TaylorIOModel(structure="lagged", hysteresis=True).fit(np.zeros(100), np.ones(100))
