"""`TaylorIOModel`: latent-state and lagged Taylor models from inputs and outputs alone."""

import numpy as np
import pytest

from taylorid import DataError, TaylorIOModel, metrics
from taylorid.dynamics import StabilityWarning


def _narx(u, y0=(0.0, 0.0)):
    """y[k] = 1.2 y[k-1] - 0.5 y[k-2] + 0.5 u[k-1] - 0.2 y[k-1]^3 + 0.1 u[k-1] y[k-2]."""
    y = np.zeros(len(u))
    y[:2] = y0
    for k in range(2, len(u)):
        y[k] = (
            1.2 * y[k - 1] - 0.5 * y[k - 2] + 0.5 * u[k - 1]
            - 0.2 * y[k - 1] ** 3 + 0.1 * u[k - 1] * y[k - 2]
        )  # fmt: skip
    return y


@pytest.fixture(scope="module")
def duffing(duffing_map):
    rng = np.random.default_rng(7)
    u = 0.3 * rng.normal(size=5000)  # bounded, also at 1.5 times the input; the cubic 8 %
    return u, duffing_map(u)


@pytest.fixture(scope="module")
def duffing_model(duffing):
    u, y = duffing
    return TaylorIOModel(n_states=2, degrees=(1, 2, 3), max_iter=60).fit(u[:4000], y[:4000])


def test_recovers_a_polynomial_state_space_system(duffing, duffing_model):
    u, y = duffing
    model = duffing_model
    # the cubic matters: the linear model of the same data is far worse
    lin = TaylorIOModel(n_states=2, degrees=(1,)).fit(u[:4000], y[:4000])
    sim = model.predict(u[4000:], y[4000:], init_window=10)
    sim_lin = lin.predict(u[4000:], y[4000:], init_window=10)
    err = metrics.nrmse(y[4010:, None], sim[10:])[0]
    err_lin = metrics.nrmse(y[4010:, None], sim_lin[10:])[0]
    assert err < 1e-4, err  # noise-free, inside the model class: free run on unseen data
    assert err < 0.05 * err_lin
    assert model.diagnostics_["initialisation"]["chosen"] == "least squares on smoothed states"
    stages = model.diagnostics_["stages"]
    assert stages[0]["cost_last"] < stages[0]["cost_first"]


def test_order_is_chosen_on_held_out_data(duffing):
    u, y = duffing
    model = TaylorIOModel(degrees=(1, 3), max_iter=5).fit(u[:4000], y[:4000])
    assert model.n_states_ == 2
    table = {int(k): v for k, v in model.diagnostics_["order_selection"].items()}
    assert table[2] < 0.5 * table[1]


def test_continuous_time_form(rng):
    # x1' = x2, x2' = -4 x1 - 0.4 x2 - 2 x1^3 + u, sampled at 20 Hz, y = x1
    from scipy.integrate import solve_ivp

    t = np.arange(4000) * 0.05
    u = np.sin(0.7 * t) + 0.5 * np.sin(2.3 * t) + 0.3 * np.sin(3.9 * t)

    def rhs(tt, x):
        uk = u[min(int(tt / 0.05), len(u) - 1)]  # zero-order hold, as the model assumes
        return [x[1], -4 * x[0] - 0.4 * x[1] - 2 * x[0] ** 3 + uk]

    y = np.empty(len(t))
    x = np.zeros(2)
    for k in range(len(t)):
        y[k] = x[0]
        x = solve_ivp(rhs, (t[k], t[k] + 0.05), x, rtol=1e-10, atol=1e-12).y[:, -1]
    model = TaylorIOModel(n_states=2, degrees=(1, 2, 3), time="continuous", substeps=2, max_iter=40)
    model.fit(u[:3000], y[:3000], dt=0.05)
    sim = model.predict(u[3000:], y[3000:], init_window=10)
    assert metrics.nrmse(y[3010:, None], sim[10:])[0] < 0.01
    assert model.equations().startswith("x1' = ")


def test_lagged_form_selects_the_true_terms(rng):
    u = 0.8 * rng.normal(size=6000)
    y = _narx(u)
    model = TaylorIOModel(  # FROLS's terms are the subject: no branch candidates (50 s more)
        structure="lagged", lags=(2, 2), degrees=(1, 2, 3), feedthrough=False, branches=None
    )
    model.fit(u[:5000], y[:5000])
    names = [nm for nm, c in zip(model.feature_names_, model.coef_[0], strict=True) if c != 0]
    for true in ("y~[k-1]^3", "y~[k-2] u~[k-1]"):
        assert true in names
    assert len(names) <= 10  # FROLS keeps few of the 35 candidates (linear ones always)
    sim = model.predict(u[5000:], y[5000:], init_window=2)
    assert metrics.nrmse(y[5002:, None], sim[2:])[0] < 1e-3


def test_initial_state_from_an_init_window(duffing, duffing_model):
    u, y = duffing
    model = duffing_model
    x0 = model.initial_state(u[4500:], y[4500:], init_window=20)
    sim = model.simulate(u[4500:], x0=x0)
    assert np.max(np.abs(sim.y[:20, 0] - y[4500:4520])) < 1e-4 * np.std(y)
    with pytest.raises(DataError, match="init_window=1 is too short for this model's 2 states"):
        model.initial_state(u[4500:], y[4500:], init_window=1)


def test_rest_state_is_an_equilibrium(duffing_model):
    model = duffing_model
    x = model.rest_state()
    sim = model.simulate(np.zeros((200, 1)), x0=x)
    assert np.allclose(sim.x, x, atol=1e-10)
    assert np.allclose(sim.y, sim.y[0], atol=1e-10)


def test_nonlinear_benchmarks_objects(duffing):
    import nonlinear_benchmarks as nb  # in the dev extra: this test never skips

    u, y = duffing
    train = [nb.Input_output_data(u=u[a : a + 2000], y=y[a : a + 2000], sampling_time=0.1)
             for a in (0, 2000)]  # fmt: skip
    test = nb.Input_output_data(u=u[4000:], y=y[4000:], sampling_time=0.1,
                                state_initialization_window_length=15)  # fmt: skip
    model = TaylorIOModel(n_states=2, max_iter=40).fit(train)
    assert model.dt_ == 0.1
    score = model.score(test)  # uses the object's init window
    assert score > 0.999
    sim = model.simulate(test)
    assert sim.y.shape == (1000, 1)
    assert model.score(test.u, test.y, init_window=15) == pytest.approx(score)
    with pytest.raises(DataError, match="Give y inside the Input_output_data"):
        TaylorIOModel().fit(train, y[:10])


@pytest.mark.parametrize(
    ("u", "y", "kwargs", "match"),
    [
        (np.zeros(30), np.zeros(30), {}, "too short"),
        (np.ones(500), np.ones(499), {}, "u has 500 samples, y has 499"),
        (np.arange(500.0), np.full(500, 3.0), {}, "Output 'y' is constant"),
        (np.zeros(500), np.zeros(500), {"degrees": (0, 3)}, "integers from 1 to 9"),
        (np.zeros(500), np.zeros(500), {"structure": "narx"}, "structure must be"),
        (np.zeros(500), np.zeros(500), {"n_states": 0}, "n_states must be"),
    ],
)
def test_bad_input_is_refused_with_a_clear_error(u, y, kwargs, match, rng):
    if match == "too short":
        u, y = rng.normal(size=30), rng.normal(size=30)
    with pytest.raises(DataError, match=match):
        TaylorIOModel(**kwargs).fit(u, y)


def test_record_too_short_for_the_order(rng):
    u = rng.normal(size=80)
    with pytest.raises(DataError, match="too short for 6 states with block_rows=12"):
        TaylorIOModel(n_states=6).fit(u, np.convolve(u, [1, 0.5])[:80])


def test_unstable_linear_start_is_stabilised_with_a_warning(rng):
    # a slowly growing oscillation: the subspace model is unstable
    u = rng.normal(size=3000)
    y = np.zeros(3000)
    for k in range(2, 3000):
        y[k] = 2.0 * 1.0005 * np.cos(0.2) * y[k - 1] - 1.0005**2 * y[k - 2] + u[k - 1]
    with pytest.warns(StabilityWarning, match="unstable and has been stabilised"):
        model = TaylorIOModel(n_states=2, degrees=(1,), max_iter=0).fit(u, y)
    assert np.max(np.abs(np.linalg.eigvals(model.linear_.A))) < 1.0


def test_clone_and_params():
    sklearn = pytest.importorskip("sklearn")
    m = TaylorIOModel(n_states=3, degrees=(1, 3), structure="state", window=64)
    c = sklearn.base.clone(m)
    assert c.get_params() == m.get_params() and c is not m
    assert "n_states=3" in repr(m)


def test_the_old_degrees_spelling_is_read_with_a_warning():
    rng = np.random.default_rng(3)
    u = rng.normal(size=600)
    y = np.convolve(u, [0.0, 0.5, 0.25], mode="full")[:600]
    with pytest.warns(FutureWarning, match=r"Read as degrees=\(1, 3\)"):
        old = TaylorIOModel(n_states=2, degrees=(3,), max_iter=0).fit(u, y)
    new = TaylorIOModel(n_states=2, degrees=(1, 3), max_iter=0).fit(u, y)
    assert old.degrees_ == new.degrees_ == (1, 3)
    np.testing.assert_array_equal(old.theta_, new.theta_)
