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


def test_an_over_parametrised_fit_is_judged_against_its_linear_model(closed_loop):
    # 5 states, about 430 parameters on 1,200 samples: the data-poor rule adds the
    # ridge-regularised candidates, and the one returned is the lowest held-out error
    # among those that pass the stress test, never above the refined linear model's
    u, y = closed_loop
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TaylorIOModel(n_states=5).fit(u[:1500], y[:1500])
    sel = model.diagnostics_["selection"]
    assert {"linear", "taylor", "taylor, ridge 0.001", "taylor, ridge 0.01"} == set(
        sel["held_out_mse"]
    )
    errors = {k: v for k, v in sel["held_out_mse"].items() if k in sel["bounded"]}
    assert sel["chosen"] == min(errors, key=errors.get)
    assert errors[sel["chosen"]] <= errors["linear"]
    assert model.candidates_[sel["chosen"]] is model
    eff = model.diagnostics_["candidates"]["taylor, ridge 0.01"]["effective_parameters"]
    assert eff < 0.5 * model.diagnostics_["n_parameters"]  # the penalty frees fewer directions


def _chain(K: int, seed: int, fs: float = 400.0) -> tuple[np.ndarray, np.ndarray]:
    """Five unit masses in a chain (springs 4000 N/m, light damping), force on the first,
    accelerations of masses 1, 3 and 5 measured at 400 Hz with 1 % noise; the joint
    between masses 2 and 3 has a cubic spring and smooth Coulomb friction. Its five modes
    (2.9 to 19.3 Hz) are sampled 20 to 140 times per period: ten states in all.
    """
    rng = np.random.default_rng(seed)
    n, k, c = 5, 4000.0, 0.4
    lap = 2 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
    lap[-1, -1] = 1
    Km, Cm = k * lap, c * lap
    t = np.arange(K) / fs
    force = sum(
        np.cos(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)) for f in np.arange(1, 80, 0.25)
    )
    force = 30 * force / force.std()

    def acc(q, v, f):
        a = -Km @ q - Cm @ v
        g = 3e6 * (q[2] - q[1]) ** 3 + 0.5 * np.tanh((v[2] - v[1]) / 0.01)
        a[1] += g
        a[2] -= g
        a[0] += f
        return a

    h, q, v = 1 / fs / 4, np.zeros(n), np.zeros(n)
    out = np.empty((K, 3))
    for i in range(K):
        f = force[i]
        out[i] = acc(q, v, f)[[0, 2, 4]]
        for _ in range(4):  # RK4, the force held over the sample
            a1 = acc(q, v, f)
            a2 = acc(q + h / 2 * v, v + h / 2 * a1, f)
            a3 = acc(q + h / 2 * (v + h / 2 * a1), v + h / 2 * a2, f)
            a4 = acc(q + h * (v + h / 2 * a2), v + h * a3, f)
            q = q + h * v + h * h / 6 * (a1 + a2 + a3)
            v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    out += 0.01 * out.std(axis=0) * rng.normal(size=out.shape)
    return force, out


def test_lightly_damped_multi_output_structure_gets_the_states_its_modes_need():
    # the old rule (horizon max(10, 2n), orders up to 6) chose 1 state here, with a
    # held-out error no better than predicting zero; the order search now grows while
    # the largest order is still the best, and the horizon is chosen on held-out data
    force, acc = _chain(9000, 0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        grown = TaylorIOModel(degrees=(1,), max_iter=0).fit(force, acc)
        capped = TaylorIOModel(degrees=(1,), max_iter=0, max_order=6, horizon=12)
        capped.fit(force, acc)
    assert grown.n_states_ >= 10, grown.diagnostics_["order_selection"]
    best = min(grown.diagnostics_["order_selection"].values())
    best_capped = min(capped.diagnostics_["order_selection"].values())
    assert best < 0.9 * best_capped, (best, best_capped)  # measured 0.63 against 0.79
    assert grown.diagnostics_["horizon"] > 12
    assert set(grown.diagnostics_["horizon_selection"]) >= {"12", "24"}
