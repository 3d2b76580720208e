"""The integral (weak) and discrete-time formulations, and term constraints."""

import numpy as np
import pytest

from taylorid import (
    TaylorModel,
    metrics,
)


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


def test_discrete_time_model(duffing):
    _, d = duffing
    m = TaylorModel(degrees=(1, 2, 3), time="discrete").fit(d.x, d.u)
    assert m.equations().startswith("x1[k+1] = ")
    res = m.simulate(d.u, t=len(d.t), x0=d.x[0])
    assert res.success and np.max(metrics.nrmse(d.x, res.x)) < 0.02
