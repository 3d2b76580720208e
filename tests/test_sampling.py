import numpy as np
import pytest
import scipy.linalg as sla

from taylorid import MonomialLibrary, sampling
from taylorid.exceptions import DataError, SingularMatrixError


@pytest.fixture(scope="module")
def theta():
    rng = np.random.default_rng(7)
    # a smooth random trajectory: successive samples are alike, as in the paper
    t = np.linspace(0, 50, 20_000)
    z = np.column_stack(
        [
            np.sin(f * t + ph)
            for f, ph in zip(rng.uniform(0.2, 2, 6), rng.uniform(0, 6, 6), strict=True)
        ]
    )
    z += 0.05 * rng.standard_normal(z.shape)
    return MonomialLibrary((1, 3)).fit_transform(z)


def test_contiguous_is_the_papers_start_and_spacing():
    np.testing.assert_array_equal(sampling.contiguous(1000, 3, start=99, spacing=5), [99, 104, 109])
    with pytest.raises(DataError, match="needs 1001 samples, but there are 1000"):
        sampling.contiguous(1000, 11, start=900, spacing=10)
    with pytest.raises(ValueError, match="spacing must be >= 1"):
        sampling.contiguous(1000, 3, spacing=0)


def test_random_is_seeded_and_distinct():
    a = sampling.random(500, 62, seed=3)
    np.testing.assert_array_equal(a, sampling.random(500, 62, seed=3))
    assert len(np.unique(a)) == 62
    with pytest.raises(DataError, match="Cannot draw 10 distinct samples from 5"):
        sampling.random(5, 10)


def test_d_optimal_beats_contiguous_and_random(theta):
    N, L = theta.shape
    best = sampling.log10_abs_det(theta, sampling.d_optimal(theta))
    contiguous = max(
        sampling.log10_abs_det(theta, sampling.contiguous(N, L, start=s, spacing=sp))
        for s in (0, 100, 5000)
        for sp in (1, 5, 50, 200)
    )
    rand = max(sampling.log10_abs_det(theta, sampling.random(N, L, seed=k)) for k in range(50))
    assert best > contiguous + 5  # orders of magnitude, not a tie
    assert best > rand + 5


def test_d_optimal_is_deterministic_and_locally_optimal(theta):
    idx = sampling.d_optimal(theta)
    np.testing.assert_array_equal(idx, sampling.d_optimal(theta))
    A = theta / np.linalg.norm(theta, axis=0)
    B = sla.solve(A[idx].T, A.T).T
    # maxvol's stopping rule: no single swap can raise |det| by more than 1 + tol
    assert np.max(np.abs(B)) <= 1 + 1e-6 + 1e-9


def test_d_optimal_rectangular_selection_grows_the_determinant(theta):
    L = theta.shape[1]
    square = sampling.log10_abs_det(theta, sampling.d_optimal(theta))
    rect = sampling.d_optimal(theta, 3 * L)
    assert len(np.unique(rect)) == 3 * L
    assert sampling.log10_abs_det(theta, rect) > square
    rand = sampling.log10_abs_det(theta, sampling.random(theta.shape[0], 3 * L, seed=0))
    assert sampling.log10_abs_det(theta, rect) > rand + 5


def test_d_optimal_prescreen_keeps_quality(theta):
    full = sampling.log10_abs_det(theta, sampling.d_optimal(theta))
    screened = sampling.log10_abs_det(theta, sampling.d_optimal(theta, max_candidates=4000))
    assert screened > full - 1.0  # within one decade of the unscreened search


def test_d_optimal_on_a_rank_deficient_basis_says_so():
    z = np.zeros((500, 2))
    z[:, 0] = np.linspace(-1, 1, 500)  # second variable never moves
    theta = MonomialLibrary((1, 3)).fit_transform(z)
    with pytest.raises(SingularMatrixError, match=r"numerical rank 2 < L = 6"):
        sampling.d_optimal(theta)


def test_d_optimal_handles_1e5_candidates():
    rng = np.random.default_rng(0)
    theta = MonomialLibrary((1, 3)).fit_transform(rng.standard_normal((100_000, 6)))
    idx = sampling.d_optimal(theta)
    assert idx.shape == (62,)
    assert sampling.log10_abs_det(theta, idx) > sampling.log10_abs_det(
        theta, sampling.random(100_000, 62, seed=0)
    )


def test_log10_abs_det_does_not_underflow():
    A = np.eye(62) * 1e-5  # det = 1e-310, below the smallest normal double
    assert np.linalg.det(A) == pytest.approx(0.0, abs=1e-300)
    assert sampling.log10_abs_det(A, np.arange(62), scaled=False) == pytest.approx(-310.0)
