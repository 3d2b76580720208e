"""Structures, forward sensitivities, windows and Levenberg-Marquardt (`taylorid.dynamics`)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from taylorid import Record
from taylorid.basis import MonomialLibrary
from taylorid.dynamics import LaggedStructure, StateSpaceStructure, make_windows, simulate_windows
from taylorid.simulation._windows import count_windows
from taylorid.solvers import levenberg_marquardt


def _state_form(rng, continuous=False, feedthrough=True, bias=False):
    n, m, p = 2, 1, 2
    lf = MonomialLibrary((1, 2, 3), bias).build(n + m)
    lg = MonomialLibrary((1, 2), bias).build(n + (m if feedthrough else 0))
    F = 0.02 * rng.normal(size=(n, lf.n_output_features_))
    F[:, lf.linear_columns_[:2]] += np.array([[0.9, 0.2], [-0.2, 0.9]]) - continuous * np.eye(2)
    G = 0.2 * rng.normal(size=(p, lg.n_output_features_))
    free_f = rng.random(F.shape) < 0.8  # some entries fixed: the packing must respect them
    return StateSpaceStructure(
        n, m, p, lf, lg, F, G, free_f, np.ones_like(G, bool),
        continuous=continuous, dt=0.3, substeps=2, feedthrough=feedthrough,
    )  # fmt: skip


def _lagged_form(rng, feedthrough):
    na, nb, m, p = 3, 2, 1, 1
    lib = MonomialLibrary((1, 2, 3)).build(na * p + nb * m)
    T = 0.03 * rng.normal(size=(p, lib.n_output_features_))
    T[0, 0] = 0.6
    return LaggedStructure(na, nb, m, p, lib, T, rng.random(T.shape) < 0.7, feedthrough=feedthrough)


def _numeric(form, theta, x0, u, h=1e-6, wrt_x0=False):
    base = x0 if wrt_x0 else theta
    cols = []
    for i in range(base.size):
        e = np.zeros(base.size)
        e[i] = h
        if wrt_x0:
            e = e.reshape(x0.shape[1:])
            yp = simulate_windows(form, theta, x0 + e, u)[0]
            ym = simulate_windows(form, theta, x0 - e, u)[0]
        else:
            yp = simulate_windows(form, theta + e, x0, u)[0]
            ym = simulate_windows(form, theta - e, x0, u)[0]
        cols.append((yp - ym) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize(
    "make",
    [
        lambda r: _state_form(r),
        lambda r: _state_form(r, continuous=True),
        lambda r: _state_form(r, feedthrough=False, bias=True),
        lambda r: _lagged_form(r, True),
        lambda r: _lagged_form(r, False),
    ],
    ids=["discrete", "continuous-rk4", "no-feedthrough-bias", "lagged-u[k]", "lagged"],
)
def test_sensitivities_are_exact(make, rng):
    form = make(rng)
    theta = (
        form.pack(form.F0, form.G0)
        if isinstance(form, StateSpaceStructure)
        else form.pack(form.Theta0)
    )
    x0 = 0.3 * rng.normal(size=(3, form.n))
    u = 0.5 * rng.normal(size=(3, 25, 1))
    _, dy, _ = simulate_windows(form, theta, x0, u, sensitivities=True)
    num = _numeric(form, theta, x0, u)
    assert np.max(np.abs(dy - num)) < 1e-7 * np.max(np.abs(num))
    if isinstance(form, StateSpaceStructure):
        _, dx, _ = simulate_windows(form, theta, x0[:1], u[:1], wrt_x0=True)
        numx = _numeric(form, theta, x0[:1], u[:1], wrt_x0=True)
        assert np.max(np.abs(dx - numx)) < 1e-7 * np.max(np.abs(numx))


@settings(max_examples=30, deadline=None)
@given(
    p=st.integers(1, 4),
    degs=st.lists(st.integers(0, 4), min_size=1, max_size=3, unique=True),
    seed=st.integers(0, 2**31),
)
def test_transform_jacobian_matches_transform_and_jacobian(p, degs, seed):
    lib = MonomialLibrary(tuple(degs)).build(p)
    z = np.random.default_rng(seed).normal(size=(7, p))
    theta, jac = lib.transform_jacobian(z)
    assert np.allclose(theta, lib.transform(z), rtol=1e-13, atol=1e-13)
    assert np.allclose(jac, lib.jacobian(z), rtol=1e-12, atol=1e-12)


def test_a_diverging_model_is_clipped_not_crashed(rng):
    form = _state_form(rng)
    F, G = form.F0.copy(), form.G0.copy()
    F[:, form.lib_f.linear_columns_[:2]] = 3.0 * np.eye(2)  # eigenvalues 3: explodes
    theta = form.pack(F, G)
    y, dy, x = simulate_windows(
        form, theta, np.ones((2, 2)), np.zeros((2, 400, 1)), sensitivities=True, bound=50.0
    )
    assert np.all(np.isfinite(y)) and np.all(np.isfinite(dy)) and np.all(np.abs(x) <= 50.0)


def test_windows_score_every_sample_after_the_burn_in_once():
    K, length, burn = 1000, 120, 20
    u = np.arange(K, dtype=float)[:, None]
    win = make_windows([Record(u=u, y=u.copy(), x=np.zeros((K, 1)))], length, burn)
    scored = np.concatenate([w[burn:, 0] for w in win.y])
    assert set(scored.astype(int)) == set(range(burn, K))
    assert len(scored) - len(set(scored)) < length  # only the last, moved-back window overlaps
    assert win.n_residuals == len(scored)


def test_a_sample_budget_keeps_windows_spread_over_every_record():
    length, burn = 100, 10
    recs = [
        Record(u=np.arange(K, dtype=float)[:, None] + 10_000 * r, y=np.zeros((K, 1)),
               x=np.zeros((K, 1)))
        for r, K in enumerate((4000, 2000))
    ]  # fmt: skip
    every = make_windows(recs, length, burn)
    some = make_windows(recs, length, burn, most=2000)
    assert len(every.x0) == count_windows([4000, 2000], length, burn) == 68
    assert len(some.x0) == count_windows([4000, 2000], length, burn, most=2000) == 20
    first = some.u[:, 0, 0]
    assert set(map(tuple, some.u[:, :, 0])) <= set(map(tuple, every.u[:, :, 0]))
    assert first[0] == 0 and first[-1] == 10_000 + 2000 - length  # from the first to the last
    assert np.sum(first >= 10_000) in (6, 7)  # each record by its share of the windows
    gaps = np.diff(np.flatnonzero(np.isin(every.u[:, 0, 0], first)))
    assert gaps.min() >= 3 and gaps.max() <= 4  # evenly spaced
    assert len(make_windows(recs, length, burn, most=10).x0) == 1  # at least one
    assert len(make_windows(recs, length, burn, most=10**6).x0) == 68


def test_levenberg_marquardt_stops_early_on_held_out_data():
    # fit a polynomial of degree 8 to noisy data; held-out error stops the fit at its best
    rng = np.random.default_rng(3)
    t = np.linspace(-1, 1, 60)
    y = np.sin(2 * t) + 0.2 * rng.normal(size=60)
    tr, ho = np.arange(60) % 3 != 0, np.arange(60) % 3 == 0
    V = np.vander(t, 9)

    def fun(th, jac):
        return V[tr] @ th - y[tr], (V[tr] if jac else None)

    def held(th):
        return float(np.mean((V[ho] @ th - y[ho]) ** 2))

    theta, trace = levenberg_marquardt(fun, np.zeros(9), held_out=held, max_iter=200, patience=5)
    assert held(theta) == pytest.approx(min(trace.held_out))
    assert trace.best_iteration == int(np.argmin(trace.held_out))
    assert trace.cost == sorted(trace.cost, reverse=True)  # every accepted step decreases


def test_damped_steps_by_cholesky_equal_those_by_eigendecomposition(rng):
    """Each damping's step by Cholesky equals the eigendecomposition's to 1e-10, and a
    rank-deficient Gauss-Newton matrix with a tiny damping (not positive definite in
    rounding) falls back to the eigendecomposition's step."""
    from taylorid.solvers._lm import DampedSystem

    J = rng.normal(size=(300, 60))
    H, g = J.T @ J, rng.normal(size=60)
    for lam in (1e-6, 1e-3, 1.0, 1e3):
        x_c = DampedSystem(H, g, cholesky=True).solve(lam)
        x_e = DampedSystem(H, g, cholesky=False).solve(lam)
        assert np.abs(x_c - x_e).max() < 1e-10 * np.abs(x_e).max(), lam
    Jd = np.hstack([J[:, :30], J[:, :30]])  # every column twice: rank 30 of 60
    Hd = Jd.T @ Jd
    Hd[0, 0] -= 1e-9  # rounding that makes it indefinite
    damped = DampedSystem(Hd, Jd.T @ rng.normal(size=300), cholesky=True)
    x = damped.solve(1e-14)
    assert damped._eig is not None and np.all(np.isfinite(x))  # the fallback solved it


def test_levenberg_marquardt_factorises_each_damping_where_the_fit_is_data_poor(monkeypatch):
    """A problem with more parameters per residual than `EIGH_FLOPS` allows takes the
    Cholesky route, and reaches the same minimum as the eigendecomposition's."""
    import taylorid.solvers._lm as lm
    from taylorid.solvers._lm import EIGH_FLOPS, levenberg_marquardt_sums

    routes = []

    class Recorded(lm.DampedSystem):
        def __init__(self, H, g, cholesky):
            routes.append(cholesky)
            super().__init__(H, g, cholesky)

    monkeypatch.setattr(lm, "DampedSystem", Recorded)
    rng = np.random.default_rng(5)
    A, b = rng.normal(size=(200, 40)), rng.normal(size=200)

    def sums(th, jac, *above):
        r = A @ th - b
        return (r @ r, A.T @ A, A.T @ r) if jac else (r @ r, None, None)

    assert EIGH_FLOPS * 40 > 200  # 40 parameters on 200 residuals: the Cholesky route
    th_c, _ = levenberg_marquardt_sums(sums, np.zeros(40), max_iter=50, n_residuals=200)
    assert routes and all(routes)
    routes.clear()
    th_e, _ = levenberg_marquardt_sums(sums, np.zeros(40), max_iter=50)
    assert routes and not any(routes)
    exact = np.linalg.lstsq(A, b, rcond=None)[0]
    assert np.abs(th_c - exact).max() < 1e-8 and np.abs(th_e - exact).max() < 1e-8


def test_levenberg_marquardt_rejects_non_finite_trials():
    # the first Gauss-Newton step from 0 lands at 6.4, where the "simulation" diverges
    def fun(th, jac):
        r = np.array([np.exp(th[0]) - np.exp(2.0)]) if th[0] < 2.5 else np.array([np.inf])
        return r, (np.array([[np.exp(th[0])]]) if jac else None)

    theta, trace = levenberg_marquardt(fun, np.array([0.0]), max_iter=50)
    assert np.all(np.isfinite(trace.cost[1:])) and theta[0] == pytest.approx(2.0, abs=1e-6)


def test_refinement_has_the_exact_jacobian_and_recovers_a_coefficient():
    """refine_simulation_error: exact sensitivities through RK4 (no finite differences)."""
    from taylorid import TaylorModel, refine_simulation_error
    from taylorid.state._refine import _structure, simulate_sensitivities

    t = np.arange(0.0, 8.0, 0.02)
    u = np.sin(1.3 * t)[:, None]
    a_true = -0.8
    from scipy.integrate import solve_ivp

    sol = solve_ivp(
        lambda tt, xx: a_true * xx + np.sin(1.3 * tt), (0, t[-1]), [0.0], t_eval=t, rtol=1e-11
    )
    x = sol.y.T  # x' = a x + u
    model = TaylorModel(degrees=(1,)).fit(x, u, x_dot=(a_true + 0.1) * x + u)  # biased start
    mask = np.ones_like(model.coef_, dtype=bool)
    structure = _structure(model, mask)
    theta = structure.pack(structure.F0, structure.G0)
    _, dX = simulate_sensitivities(structure, theta, x[0], u, 0.02, substeps=2)
    h = 1e-6
    for j in range(len(theta)):
        e = np.zeros_like(theta)
        e[j] = h
        Xp, _ = simulate_sensitivities(structure, theta + e, x[0], u, 0.02, substeps=2)
        Xm, _ = simulate_sensitivities(structure, theta - e, x[0], u, 0.02, substeps=2)
        fd = (Xp - Xm)[:, 0] / (2 * h)
        np.testing.assert_allclose(dX[:, 0, j], fd, rtol=1e-6, atol=1e-9)
    res = refine_simulation_error(model, [(x[0], u, x[:, 0], 0.02)], max_nfev=20)
    assert res.cost_after < 1e-3 * res.cost_before
    assert abs(res.model.coef_[0, 0] - a_true) < 1e-3
