"""Derivative estimators: the registry contract, convergence orders, noise-driven smoothing."""

import numpy as np
import pytest

from taylorid import (
    DataError,
    differentiation,
    get_differentiator,
    metrics,
)

ALL = differentiation.list_differentiators()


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
        dx, valid = differentiation.FiniteDifference(order=order)(np.sin(3 * t), t)
        errs.append(np.max(np.abs(dx[valid] - 3 * np.cos(3 * t[valid]))[5:-5]))
        hs.append(t[1] - t[0])
    rates = np.diff(np.log(errs)) / np.diff(np.log(hs))
    assert np.all(rates > order - 0.3), rates


def test_fourth_order_on_uneven_sampling():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.5, 1.5, 400)) * 1e-2
    dx, valid = differentiation.FiniteDifference(order=4)(np.sin(t), t)
    assert np.max(np.abs(dx[valid] - np.cos(t[valid]))) < 1e-6
    assert (~valid).sum() == 4


def test_savgol_refuses_uneven_sampling():
    t = np.r_[0.0, 0.1, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2]
    with pytest.raises(DataError, match="uniformly sampled t"):
        differentiation.SavitzkyGolay(window=5, polyorder=2)(t, t)


def test_smoothers_choose_their_smoothing_from_the_noise():
    t = np.linspace(0, 10, 2001)
    rng = np.random.default_rng(2)
    for sigma in (0.001, 0.05):
        x = np.sin(t) + sigma * rng.standard_normal(t.size)
        w = differentiation.Whittaker()
        dx, _ = w(x, t)
        assert w.noise_sigma_[0] == pytest.approx(sigma, rel=0.15)
        err = metrics.nrmse(np.cos(t)[50:-50], dx[50:-50])[0]
        fd_err = metrics.nrmse(np.cos(t)[50:-50], np.gradient(x, t)[50:-50])[0]
        assert err < 0.2 * fd_err or err < 0.01


# ----------------------------------------------------------- integral form, terms
