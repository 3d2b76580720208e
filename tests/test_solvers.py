import warnings

import numpy as np
import pytest

from taylorid import STLSQ, ExactSolver, IllConditionedWarning, LeastSquares, MonomialLibrary, Ridge
from taylorid.exceptions import DataError, SingularMatrixError
from taylorid.solvers import get_solver


@pytest.fixture
def problem(rng):
    z = rng.uniform(-1, 1, size=(400, 3))
    theta = MonomialLibrary((1, 2, 3)).fit_transform(z)
    coef = rng.standard_normal((theta.shape[1], 2))
    return theta, coef, theta @ coef


def test_least_squares_recovers_coefficients(problem):
    theta, coef, b = problem
    s = LeastSquares()
    got = s.solve(theta, b)
    np.testing.assert_allclose(got, coef, rtol=1e-10, atol=1e-10)
    d = s.diagnostics_
    assert d["rank"] == theta.shape[1] and d["cond"] < 1e4 and d["n_samples"] == 400
    # the residual norm comes from the Gram identity on the normal path: exact to about
    # sqrt(eps) |b|, not to eps (4.8e-7 here on one machine's BLAS, 0 on another's)
    assert np.all(d["residual_norm"] < 1e-7 * np.linalg.norm(b, axis=0))


def test_least_squares_tsqr_matches_one_block(problem):
    theta, _, b = problem
    b = b + np.random.default_rng(1).standard_normal(b.shape)
    one = LeastSquares(chunk_size=10**6).solve(theta, b)
    many = LeastSquares(chunk_size=37).solve(theta, b)
    np.testing.assert_allclose(many, one, rtol=1e-11, atol=1e-12)
    ref = np.linalg.lstsq(theta, b, rcond=None)[0]
    np.testing.assert_allclose(one, ref, rtol=1e-9, atol=1e-10)


def test_exact_equals_least_squares_when_n_equals_l(problem):
    theta, _, b = problem
    L = theta.shape[1]
    sq, bq = theta[:L], b[:L] + 0.1
    np.testing.assert_allclose(
        ExactSolver(selection="contiguous").solve(sq, bq), LeastSquares().solve(sq, bq), rtol=1e-8
    )


@pytest.mark.parametrize("selection", ["d_optimal", "contiguous", "random"])
def test_exact_solver_strategies_recover_and_report(problem, selection):
    theta, coef, b = problem
    s = ExactSolver(selection=selection, seed=0, spacing=3)
    np.testing.assert_allclose(s.solve(theta, b), coef, rtol=1e-7, atol=1e-8)
    d = s.diagnostics_
    assert d["selection"].shape == (theta.shape[1],)
    assert d["log10_abs_det_scaled"] <= 0.0
    _sign, logdet = np.linalg.slogdet(theta[d["selection"]])
    assert d["log10_abs_det"] == pytest.approx(logdet / np.log(10))


def test_exact_solver_reports_a_singular_matrix():
    z = np.zeros((100, 2))
    z[:, 0] = np.linspace(0, 1, 100)
    z[:, 1] = 2 * z[:, 0]  # collinear: A is singular for any selection
    theta = MonomialLibrary((1,)).fit_transform(z)
    with pytest.raises(
        SingularMatrixError, match=r"rank 1 < 2, log10\|det A\| = .*cond = .*spacing.*d_optimal"
    ):
        ExactSolver(selection="contiguous").solve(theta, z[:, 0])


def test_exact_solver_needs_l_samples():
    with pytest.raises(DataError, match="at least L = 3 samples.*got 2"):
        ExactSolver().solve(np.ones((2, 3)), np.ones(2))
    with pytest.raises(DataError, match="exactly L = 3 sample indices, got 2"):
        ExactSolver(selection=np.array([0, 1])).solve(np.eye(3), np.ones(3))
    with pytest.raises(DataError, match="repeated"):
        ExactSolver(selection=np.array([0, 1, 1])).solve(np.eye(3), np.ones(3))


def test_ill_conditioning_warns(rng):
    x = rng.standard_normal(300)
    theta = np.column_stack([x, x + 1e-12 * rng.standard_normal(300)])
    with pytest.warns(IllConditionedWarning, match="cond = "):
        LeastSquares().solve(theta, x)


def test_rank_deficiency_warns_and_gives_min_norm(rng):
    x = rng.standard_normal(300)
    theta = np.column_stack([x, x])
    with pytest.warns(IllConditionedWarning, match="rank 1 < 2"):
        coef = LeastSquares().solve(theta, 2 * x)
    np.testing.assert_allclose(coef.ravel(), [1.0, 1.0], rtol=1e-8)


def test_ridge_shrinks_and_tends_to_least_squares(problem):
    theta, coef, b = problem
    np.testing.assert_allclose(Ridge(alpha=1e-14).solve(theta, b), coef, rtol=1e-5, atol=1e-6)
    assert np.linalg.norm(Ridge(alpha=1.0).solve(theta, b)) < np.linalg.norm(coef)
    with pytest.raises(ValueError, match="non-negative"):
        Ridge(alpha=-1).solve(theta, b)


def test_stlsq_finds_the_sparse_support(rng):
    z = rng.uniform(-1, 1, size=(2000, 3))
    theta = MonomialLibrary((1, 2, 3)).fit_transform(z)
    coef = np.zeros(theta.shape[1])
    coef[[0, 4, 12]] = [1.5, -0.7, 2.0]
    b = theta @ coef + 1e-3 * rng.standard_normal(2000)
    s = STLSQ(threshold=0.02)
    got = s.solve(theta, b).ravel()
    assert np.flatnonzero(got).tolist() == [0, 4, 12]
    np.testing.assert_allclose(got[[0, 4, 12]], coef[[0, 4, 12]], rtol=1e-2)
    assert s.diagnostics_["n_active"].tolist() == [3]


def test_solver_registry():
    assert isinstance(get_solver("lstsq"), LeastSquares)
    with pytest.raises(ValueError, match="Unknown solver 'qr'.*'exact'"):
        get_solver("qr")


def test_no_warning_on_well_conditioned(problem):
    theta, _, b = problem
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        LeastSquares().solve(theta, b)
