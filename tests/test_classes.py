"""Classes of systems, not benchmarks: the automatic fit on synthetic records of each class.

Each test builds a record of one class that the tool will meet on real data it
has never seen (a short closed-loop record, ...), fits with the defaults, and
asserts on later data of the same system: the fit never loses to its own
linear model, and beats it where the class is nonlinear.
"""

import warnings

import numpy as np
import pytest

from taylorid import TaylorIOModel, metrics


def _closed_loop(K: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A PI loop around a mass with a cubic spring; the plant input u and measured y.

    ``r`` is a random staircase (a step every 60 samples), ``y`` carries 2 % noise,
    which the controller feeds back into ``u``: the input is correlated with the
    noise, as in every closed-loop record.
    """
    rng = np.random.default_rng(seed)
    r = np.repeat(rng.uniform(-1, 1, K // 60 + 1), 60)[:K]
    x, integ = np.zeros(2), 0.0
    u, y = np.empty(K), np.empty(K)
    for k in range(K):
        y[k] = x[0] + 0.02 * rng.normal()
        e = r[k] - y[k]
        integ += 0.01 * e
        u[k] = 0.5 * e + integ
        acc = -x[0] - 0.6 * x[0] ** 3 - 0.3 * x[1] + u[k]
        x = np.array([x[0] + 0.1 * x[1], x[1] + 0.1 * acc])
    return u, y


def _later_nrmse(model: TaylorIOModel, u: np.ndarray, y: np.ndarray, w: int = 50) -> float:
    sim = model.predict(u, y, init_window=w)
    return float(metrics.nrmse(y[w:, None], sim[w:])[0])


@pytest.fixture(scope="module")
def closed_loop():
    return _closed_loop(3000, 1)


def test_short_closed_loop_record_beats_its_linear_model(closed_loop):
    u, y = closed_loop
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TaylorIOModel().fit(u[:1500], y[:1500])
    sel = model.diagnostics_["selection"]
    assert set(sel["held_out_mse"]) == {"linear", "taylor"}
    assert sel["chosen"] == "taylor", sel
    err = _later_nrmse(model, u[1500:], y[1500:])
    err_lin = _later_nrmse(model.candidates_["linear"], u[1500:], y[1500:])
    assert err < 0.5 * err_lin, (err, err_lin)  # measured: 0.067 against 0.183


def test_an_over_parametrised_fit_never_loses_to_its_linear_model(closed_loop):
    # 5 states, about 430 parameters on 1,200 samples: whichever candidate is returned
    # stays bounded and simulates later data no worse than the refined linear model
    u, y = closed_loop
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TaylorIOModel(n_states=5).fit(u[:1500], y[:1500])
    sel = model.diagnostics_["selection"]
    lin = model.candidates_["linear"]
    err, err_lin = _later_nrmse(model, u[1500:], y[1500:]), _later_nrmse(lin, u[1500:], y[1500:])
    assert np.isfinite(err)
    assert err <= err_lin * (1 + 1e-9), (sel, err, err_lin)
    assert model.candidates_[sel["chosen"]] is model
