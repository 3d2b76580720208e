import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.base import clone

from taylorid import (
    STLSQ,
    DataError,
    ExactSolver,
    MonomialLibrary,
    NotFittedError,
    Ridge,
    TaylorModel,
)
from taylorid.studies.systems import Duffing


@pytest.fixture(scope="module")
def duffing_data():
    sys = Duffing()
    t = np.linspace(0, 40, 8001)
    u = 0.8 * np.sin(0.7 * t) + 0.5 * np.sin(2.3 * t)
    d = sys.simulate(t, u, x0=[0.5, 0.0])
    return sys, d


def test_recovers_a_known_polynomial_system_to_1e8(duffing_data):
    sys, d = duffing_data
    model = TaylorModel(degrees=(1, 3)).fit(d.x, d.u, x_dot=d.x_dot)
    truth = sys.taylor_coefficients((1, 3))
    rel = np.max(np.abs(model.coef_ - truth)) / np.max(np.abs(truth))
    assert rel < 1e-8
    assert model.feature_names_[:3] == ["x1", "x2", "u1"]
    assert model.powers_.shape == (13, 3)


@settings(max_examples=25, deadline=None)
@given(
    n=st.integers(1, 3),
    m=st.integers(0, 2),
    degrees=st.sampled_from([(1,), (1, 2), (1, 3), (0, 1, 2), (1, 2, 3)]),
    seed=st.integers(0, 2**32 - 1),
)
def test_random_polynomial_models_are_recovered(n, m, degrees, seed):
    rng = np.random.default_rng(seed)
    lib = MonomialLibrary(degrees).fit(np.zeros((1, n + m)))
    L = lib.n_output_features_
    coef = rng.uniform(-2, 2, size=(n, L))
    x = rng.uniform(-1.5, 1.5, size=(max(4 * L, 60), n))
    u = rng.uniform(-1, 1, size=(x.shape[0], m)) if m else None
    z = x if u is None else np.hstack([x, u])
    x_dot = lib.transform(z) @ coef.T
    model = TaylorModel(degrees=degrees).fit(x, u, x_dot=x_dot)
    np.testing.assert_allclose(model.coef_, coef, rtol=1e-7, atol=1e-7)


def test_exact_equals_least_squares_with_l_samples(duffing_data):
    _, d = duffing_data
    L = 13
    idx = np.arange(0, 13 * 400, 400)
    x, u, xd = d.x[idx], d.u[idx], d.x_dot[idx] + 1e-3  # inconsistent data: still equal
    exact = TaylorModel(solver=ExactSolver(selection=np.arange(L))).fit(x, u, x_dot=xd)
    lsq = TaylorModel().fit(x, u, x_dot=xd)
    np.testing.assert_allclose(exact.coef_, lsq.coef_, rtol=1e-7, atol=1e-9)


def test_predictions_are_invariant_to_units(duffing_data):
    _, d = duffing_data
    rng = np.random.default_rng(0)
    xd = d.x_dot + 0.01 * rng.standard_normal(d.x_dot.shape)  # a noisy, non-exact fit
    base = TaylorModel().fit(d.x, d.u, x_dot=xd)
    k = 1000.0  # x1 in mm instead of m
    x2 = d.x * [k, 1.0]
    scaled = TaylorModel().fit(x2, d.u * 1e-3, x_dot=xd * [k, 1.0])
    np.testing.assert_allclose(
        scaled.predict(x2, d.u * 1e-3), base.predict(d.x, d.u) * [k, 1.0], rtol=1e-8, atol=1e-9
    )


def test_derivatives_estimated_from_t(duffing_data):
    sys, d = duffing_data
    model = TaylorModel().fit(d.x, d.u, t=d.t)
    truth = sys.taylor_coefficients()
    assert np.max(np.abs(model.coef_ - truth)) < 1e-3  # central differences, dt = 5 ms
    model_dt = TaylorModel().fit(d.x, d.u, t=d.t[1] - d.t[0])
    np.testing.assert_allclose(model_dt.coef_, model.coef_, rtol=1e-6, atol=1e-9)


def test_output_equation(duffing_data):
    _, d = duffing_data
    y = np.column_stack([d.x[:, 0] + 0.5 * d.x[:, 1] ** 3, d.u[:, 0] * d.x[:, 0]])
    model = TaylorModel(degrees=(1, 2, 3)).fit(d.x, d.u, x_dot=d.x_dot, y=y)
    np.testing.assert_allclose(model.predict_output(d.x, d.u), y, atol=1e-9)
    assert model.coef_output_.shape == (2, model.coef_.shape[1])
    assert "y1 = 1.0000 x1 + 0.5000 x2^3" in model.equations(tol=1e-9)


def test_dataframes_give_names(duffing_data):
    _, d = duffing_data
    X = pd.DataFrame(d.x, columns=["q", "qd"])
    U = pd.DataFrame(d.u, columns=["force"])
    model = TaylorModel(degrees=(1, 3)).fit(X, U, x_dot=d.x_dot)
    assert model.state_names_ == ["q", "qd"] and model.input_names_ == ["force"]
    eq = model.equations(precision=4, tol=1e-9).splitlines()
    assert eq[0] == "q' = 1.0000 qd"
    assert eq[1] == "qd' = -1.0000 q - 0.2000 qd + 1.0000 force - 0.5000 q^3"


def test_several_experiments_are_not_joined(duffing_data):
    sys, d = duffing_data
    half = len(d.t) // 2
    # two experiments fitted together with derivatives estimated inside each
    model = TaylorModel().fit(
        [d.x[:half], d.x[half:]], [d.u[:half], d.u[half:]], t=[d.t[:half], d.t[half:]]
    )
    joined_wrongly = np.vstack([d.x[half:], d.x[:half]])  # a jump if the ends were joined
    bad = TaylorModel().fit(joined_wrongly, np.vstack([d.u[half:], d.u[:half]]), t=d.t)
    truth = sys.taylor_coefficients()
    assert np.max(np.abs(model.coef_ - truth)) < 1e-3
    assert np.max(np.abs(bad.coef_ - truth)) > 10 * np.max(np.abs(model.coef_ - truth))
    assert model.diagnostics_["n_trajectories"] == 2


def test_sklearn_clone_and_params():
    model = TaylorModel(degrees=(1, 3), solver=Ridge(alpha=0.1))
    params = model.get_params()
    assert params["solver__alpha"] == 0.1 and params["degrees"] == (1, 3)
    c = clone(model)
    assert c.get_params()["solver__alpha"] == 0.1 and c.solver is not model.solver
    model.set_params(solver__alpha=0.5, degrees=(1,))
    assert model.solver.alpha == 0.5 and model.degrees == (1,)
    with pytest.raises(ValueError, match="Invalid parameter 'degree'"):
        model.set_params(degree=2)
    assert repr(TaylorModel(degrees=(1,))) == "TaylorModel(degrees=(1,))"


def test_not_fitted():
    with pytest.raises(NotFittedError, match="not fitted yet"):
        TaylorModel().predict(np.zeros((3, 2)))


def test_score_is_r2(duffing_data):
    _, d = duffing_data
    model = TaylorModel().fit(d.x, d.u, x_dot=d.x_dot)
    assert model.score(d.x, d.u, x_dot=d.x_dot) == pytest.approx(1.0, abs=1e-12)
    linear = TaylorModel(degrees=(1,)).fit(d.x, d.u, x_dot=d.x_dot)
    assert 0.5 < linear.score(d.x, d.u, x_dot=d.x_dot) < 1.0


def test_sparse_model_with_stlsq(duffing_data):
    _sys, d = duffing_data
    model = TaylorModel(degrees=(1, 2, 3), solver=STLSQ(threshold=0.01)).fit(d.x, d.u, t=d.t)
    names = np.array(model.feature_names_)
    assert set(names[model.coef_[1] != 0]) == {"x1", "x2", "u1", "x1^3"}
    assert set(names[model.coef_[0] != 0]) == {"x2"}


def test_standard_errors_cover_the_truth(duffing_data):
    sys, d = duffing_data
    rng = np.random.default_rng(3)
    xd = d.x_dot + 0.05 * rng.standard_normal(d.x_dot.shape)
    model = TaylorModel().fit(d.x, d.u, x_dot=xd)
    z = (model.coef_ - sys.taylor_coefficients()) / model.coef_stderr_
    assert np.mean(np.abs(z) < 1.96) > 0.8  # about 95 % of 26 coefficients
    assert "±" in model.equations(uncertainty=True)


# ---------------------------------------------------------------- bad input
def _xu(n=100):
    rng = np.random.default_rng(0)
    return rng.standard_normal((n, 2)), rng.standard_normal((n, 1))


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (
            lambda x, u: dict(
                x=np.where(np.arange(100)[:, None] == 17, [[0, np.nan]], x), u=u, t=0.1
            ),
            r"x contains NaN in column 'x2' \(index 1\), first at row 17",
        ),
        (
            lambda x, u: dict(x=x, u=np.where(np.arange(100)[:, None] == 5, np.inf, u), t=0.1),
            r"u contains inf in column 'u1' \(index 0\), first at row 5",
        ),
        (
            lambda x, u: dict(x=x, u=u[:99], t=0.1),
            r"inconsistent numbers of samples: \[x: 100, u: 99\]",
        ),
        (
            lambda x, u: dict(x=x[:, 0], u=u, t=0.1),
            r"Expected 2D array for x, got 1D.*reshape\(-1, 1\)",
        ),
        (lambda x, u: dict(x=x[:8], u=u[:8], t=0.1), r"8 usable samples for L = 13.*At least 13"),
        (
            lambda x, u: dict(x=x, u=u, t=np.r_[np.arange(50), 49, np.arange(51, 100)] * 0.1),
            r"t must be strictly increasing, but it is repeated at row 50",
        ),
        (
            lambda x, u: dict(x=x, u=u, t=np.r_[np.arange(60), 10, np.arange(61, 100)] * 0.1),
            r"decreasing at row 60",
        ),
        (lambda x, u: dict(x=x, u=u, t=np.arange(99) * 0.1), r"\[x: 100, t: 99\]"),
        (lambda x, u: dict(x=x, u=u), r"Pass x_dot .* or t"),
        (lambda x, u: dict(x=x, u=u, t=-0.1), "positive number"),
    ],
)
def test_bad_input_is_named(make, match):
    x, u = _xu()
    with pytest.raises(DataError, match=match):
        TaylorModel().fit(**make(x, u))


def test_dataframe_nan_names_the_column():
    x, u = _xu()
    X = pd.DataFrame(x, columns=["pos", "vel"])
    X.iloc[42, 0] = np.nan
    with pytest.raises(DataError, match=r"column 'pos' \(index 0\), first at row 42"):
        TaylorModel().fit(X, u, t=0.1)


def test_singular_exact_system_is_reported():
    x, u = _xu()
    u[:] = 1.0  # constant input: its column equals... no constant column, but u^3 == u
    with pytest.raises(DataError, match=r"numerically singular.*log10\|det A\|.*cond"):
        TaylorModel(solver=ExactSolver(selection="contiguous")).fit(x, u, t=0.1)
