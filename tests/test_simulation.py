"""Bounded simulation: divergence, budgets, the guard, input holds, exported callables."""

import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from taylorid import (
    SimulationWarning,
    TaylorModel,
    metrics,
)
from taylorid.dynamics import simulate_ode
from taylorid.studies.systems import Duffing


def test_diverging_model_stops_with_success_false():
    with pytest.warns(SimulationWarning, match="left the bound"):
        res = simulate_ode(lambda x, u: x**2, np.array([1.0]), np.linspace(0, 2, 201), bound=1e3)
    assert not res.success and res.t[-1] < 1.0 and len(res.t) == len(res.x)
    assert np.all(np.abs(res.x) <= 1e3)


def test_step_budget_stops_a_hanging_run():
    stiff = lambda x, u: -1e7 * (x - np.cos(1e3 * x))  # noqa: E731
    with pytest.warns(SimulationWarning, match="right-hand-side evaluations"):
        res = simulate_ode(
            stiff, np.array([0.0]), np.linspace(0, 1, 11), method="RK45", max_nfev=500
        )
    assert not res.success


def test_model_simulate_guard_uses_training_range(duffing):
    _, d = duffing
    m = TaylorModel(degrees=(1, 3)).fit(d.x, d.u, x_dot=d.x_dot)
    m.coef_[1] *= -1.0  # make it unstable
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        res = m.simulate(d.u, t=d.t, x0=d.x[0])
    assert not res.success and any(issubclass(w.category, SimulationWarning) for w in rec)
    assert np.all(np.abs(res.x) <= 10 * np.abs(d.x).max(axis=0) + 1e-9)


@pytest.mark.parametrize("hold", ["cubic", "linear", "zoh"])
def test_simulate_matches_truth_for_each_hold(duffing, hold):
    _, d = duffing
    m = TaylorModel(degrees=(1, 3)).fit(d.x, d.u, x_dot=d.x_dot)
    n = 2001
    res = m.simulate(d.u[:n], t=d.t[:n], x0=d.x[0], hold=hold, rtol=1e-8)
    assert res.success
    tol = {"cubic": 1e-4, "linear": 1e-3, "zoh": 2e-2}[hold]
    assert np.max(metrics.nrmse(d.x[:n], res.x)) < tol


def test_exported_callables_drive_solve_ivp(duffing):
    _, d = duffing
    y = d.x[:, :1] + d.x[:, 1:] ** 3
    m = TaylorModel(degrees=(1, 3)).fit(d.x, d.u, x_dot=d.x_dot, y=y)
    sol = solve_ivp(lambda t, x: m.f(t, x, [0.0]), (0, 5), d.x[0], rtol=1e-9, atol=1e-12)
    ref = solve_ivp(
        lambda t, x: Duffing().rhs(x[None], [[0.0]])[0], (0, 5), d.x[0], rtol=1e-9, atol=1e-12
    )
    np.testing.assert_allclose(sol.y[:, -1], ref.y[:, -1], atol=1e-6)
    assert m.g(0.0, d.x[10], d.u[10]) == pytest.approx(y[10, 0], abs=1e-9)
