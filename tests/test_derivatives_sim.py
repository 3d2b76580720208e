import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from taylorid import (
    STLSQ,
    DataError,
    SimulationWarning,
    TaylorModel,
    derivatives,
    get_differentiator,
    metrics,
)
from taylorid.selection import information_criterion, select_model
from taylorid.simulation import simulate_ode
from taylorid.systems import Duffing

ALL = derivatives.list_differentiators()


def test_registry_lists_every_estimator():
    assert set(ALL) >= {"auto", "fd", "kalman", "savgol", "spline", "whittaker"}
    with pytest.raises(ValueError, match="Unknown derivative estimator 'magic'"):
        get_differentiator("magic")


@pytest.mark.parametrize("name", ALL)
def test_contract_every_estimator(name):
    """Shape, alignment, explicit trimming, and accuracy on a smooth noise-free signal."""
    t = np.linspace(0.0, 4.0, 801)
    x = np.column_stack([np.sin(2 * t), np.exp(-t) + 0.3 * t**2])
    truth = np.column_stack([2 * np.cos(2 * t), -np.exp(-t) + 0.6 * t])
    est = get_differentiator(name)
    dx, valid = est(x, t)
    assert dx.shape == x.shape and valid.shape == (801,) and valid.dtype == bool
    assert valid[10:-10].all()
    err = np.max(np.abs(dx[valid][10:-10] - truth[valid][10:-10]), axis=0)
    assert np.all(err < 2e-3), (name, err)
    dx1, _ = est(x[:, 0], t)  # 1-D in, 1-D out
    assert dx1.shape == (801,)


@pytest.mark.parametrize("order", [2, 4])
def test_finite_difference_convergence_order(order):
    errs = []
    hs = []
    for n in (101, 201, 401):
        t = np.linspace(0, 1, n)
        dx, valid = derivatives.FiniteDifference(order=order)(np.sin(3 * t), t)
        errs.append(np.max(np.abs(dx[valid] - 3 * np.cos(3 * t[valid]))[5:-5]))
        hs.append(t[1] - t[0])
    rates = np.diff(np.log(errs)) / np.diff(np.log(hs))
    assert np.all(rates > order - 0.3), rates


def test_fourth_order_on_uneven_sampling():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.5, 1.5, 400)) * 1e-2
    dx, valid = derivatives.FiniteDifference(order=4)(np.sin(t), t)
    assert np.max(np.abs(dx[valid] - np.cos(t[valid]))) < 1e-6
    assert (~valid).sum() == 4


def test_savgol_refuses_uneven_sampling():
    t = np.r_[0.0, 0.1, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2]
    with pytest.raises(DataError, match="uniformly sampled t"):
        derivatives.SavitzkyGolay(window=5, polyorder=2)(t, t)


def test_smoothers_choose_their_smoothing_from_the_noise():
    t = np.linspace(0, 10, 2001)
    rng = np.random.default_rng(2)
    for sigma in (0.001, 0.05):
        x = np.sin(t) + sigma * rng.standard_normal(t.size)
        w = derivatives.Whittaker()
        dx, _ = w(x, t)
        assert w.noise_sigma_[0] == pytest.approx(sigma, rel=0.15)
        err = metrics.nrmse(np.cos(t)[50:-50], dx[50:-50])[0]
        fd_err = metrics.nrmse(np.cos(t)[50:-50], np.gradient(x, t)[50:-50])[0]
        assert err < 0.2 * fd_err or err < 0.01


# ----------------------------------------------------------- integral form, terms
@pytest.fixture(scope="module")
def duffing():
    t = np.linspace(0, 40, 8001)
    u = 0.8 * np.sin(0.7 * t) + 0.5 * np.sin(2.3 * t)
    return Duffing(), Duffing().simulate(t, u, x0=[0.5, 0.0])


@pytest.mark.parametrize("quadrature", ["trapezoid", "simpson"])
def test_integral_form_recovers_duffing(duffing, quadrature):
    sys, d = duffing
    m = TaylorModel(formulation="integral", window=20, quadrature=quadrature).fit(d.x, d.u, t=d.t)
    tol = 1e-3 if quadrature == "trapezoid" else 1e-5
    assert np.max(np.abs(m.coef_ - sys.taylor_coefficients())) < tol


def test_integral_form_is_robust_to_noise(duffing):
    sys, d = duffing
    rng = np.random.default_rng(0)
    xn = d.x + 0.02 * d.x.std(axis=0) * rng.standard_normal(d.x.shape)
    integ = TaylorModel(formulation="integral", window=40).fit(xn, d.u, t=d.t)
    fd = TaylorModel(differentiation="fd", smooth_states=False).fit(xn, d.u, t=d.t)
    auto = TaylorModel().fit(xn, d.u, t=d.t)
    truth = sys.taylor_coefficients()
    err_fd = np.max(np.abs(fd.coef_ - truth))
    # here (5 ms steps, a slow oscillator) the noise in the regressors dominates
    # the error: measured 0.039 (fd), 0.027 (integral), 0.021 (auto, smoothed states)
    assert np.max(np.abs(integ.coef_ - truth)) < 0.8 * err_fd
    assert np.max(np.abs(auto.coef_ - truth)) < 0.6 * err_fd


def test_keep_and_drop_terms(duffing):
    sys, d = duffing
    odd = TaylorModel(degrees=(1, 2, 3), keep_terms="odd").fit(d.x, d.u, x_dot=d.x_dot)
    assert set(odd.powers_.sum(axis=1)) == {1, 3}
    assert len(odd.feature_names_) == 3 + 10
    np.testing.assert_allclose(odd.coef_, sys.taylor_coefficients((1, 3)), atol=1e-8)
    dropped = TaylorModel(drop_terms=["u1^3", "x2^3"]).fit(d.x, d.u, x_dot=d.x_dot)
    assert "u1^3" not in dropped.feature_names_ and len(dropped.feature_names_) == 11
    assert dropped.predict(d.x, d.u).shape == d.x.shape
    with pytest.raises(ValueError, match="term 'x9' that is not in the basis"):
        TaylorModel(keep_terms=["x9"]).fit(d.x, d.u, x_dot=d.x_dot)


def test_select_model_by_cv_and_bic(duffing):
    _, d = duffing
    cands = [{"degrees": (1,)}, {"degrees": (1, 3)}, {"degrees": (1, 2, 3, 4, 5)}]
    cv = select_model(TaylorModel(), cands, d.x, d.u, d.t)
    assert cv.best_params == {"degrees": (1, 3)} or cv.best_params == {"degrees": (1, 2, 3, 4, 5)}
    assert cv.table[0]["score"] > 10 * cv.table[1]["score"]  # linear is clearly worse
    rng = np.random.default_rng(1)
    xd = d.x_dot + 0.05 * rng.standard_normal(d.x.shape)
    bic = select_model(TaylorModel(), cands, d.x, d.u, x_dot=xd, criterion="bic")
    assert bic.best_params == {"degrees": (1, 3)}  # BIC penalises the 56-term quintic
    sparse = select_model(
        TaylorModel(degrees=(1, 2, 3)),
        [{"solver": STLSQ(t)} for t in (0.0, 0.01)],
        d.x,
        d.u,
        x_dot=xd,
        criterion="bic",
    )
    assert sparse.best_params["solver"].threshold == 0.01
    assert information_criterion(sparse.best_model, "aic") < information_criterion(
        TaylorModel(degrees=(1, 2, 3)).fit(d.x, d.u, x_dot=xd), "aic"
    )


# ---------------------------------------------------------------- simulation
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
        res = m.simulate(d.x[0], d.t, d.u)
    assert not res.success and any(issubclass(w.category, SimulationWarning) for w in rec)
    assert np.all(np.abs(res.x) <= 10 * np.abs(d.x).max(axis=0) + 1e-9)


@pytest.mark.parametrize("hold", ["cubic", "linear", "zoh"])
def test_simulate_matches_truth_for_each_hold(duffing, hold):
    _, d = duffing
    m = TaylorModel(degrees=(1, 3)).fit(d.x, d.u, x_dot=d.x_dot)
    n = 2001
    res = m.simulate(d.x[0], d.t[:n], d.u[:n], hold=hold, rtol=1e-8)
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


def test_discrete_time_model(duffing):
    _, d = duffing
    m = TaylorModel(degrees=(1, 2, 3), time="discrete").fit(d.x, d.u)
    assert m.equations().startswith("x1[k+1] = ")
    res = m.simulate(d.x[0], len(d.t), d.u)
    assert res.success and np.max(metrics.nrmse(d.x, res.x)) < 0.02


def test_validate_several_experiments(duffing):
    _, d = duffing
    m = TaylorModel(degrees=(1, 3)).fit(d.x, d.u, x_dot=d.x_dot)
    rep = m.validate(
        [d.x[:2000], d.x[4000:6000]], [d.u[:2000], d.u[4000:6000]], [d.t[:2000], d.t[4000:6000]]
    )
    assert len(rep.rows) == 4 and {r["experiment"] for r in rep.rows} == {0, 1}
    assert all(r["free_run_nrmse"] < 1e-3 for r in rep.rows)
    assert "experiment" in str(rep)
