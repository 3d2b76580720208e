"""The same model for any number of threads: BLAS's and the compiled kernel's."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

import taylorid.utils._threads as threads
from taylorid import TaylorIOModel
from taylorid.utils._threads import GRAM_ROWS, GRAM_SPLIT, gram, one_blas_thread


@pytest.mark.parametrize("shape", [(GRAM_SPLIT + 17, 40), (6 * GRAM_ROWS, 200), (500, 700)])
def test_the_gauss_newton_sums_have_the_same_bits_on_one_thread_and_on_two(shape, monkeypatch):
    rng = np.random.default_rng(3)
    J, r = rng.normal(size=shape), rng.normal(size=shape[0])
    with one_blas_thread():
        monkeypatch.setattr(threads, "_threads", lambda: 1)
        H1, g1 = gram(J, r)
        monkeypatch.setattr(threads, "_threads", lambda: 2)
        H2, g2 = gram(J, r)
    assert np.array_equal(H1, H2) and np.array_equal(g1, g2)
    np.testing.assert_allclose(H1, J.T @ J, rtol=1e-12, atol=1e-12 * np.abs(H1).max())
    np.testing.assert_allclose(g1, J.T @ r, rtol=1e-12, atol=1e-12 * np.abs(g1).max())
    H, g = gram(J, r)  # outside the block: one product, as BLAS makes it
    assert np.array_equal(H, J.T @ J) and np.array_equal(g, J.T @ r)


def test_a_fit_runs_its_linear_algebra_on_one_blas_thread_and_restores_the_callers():
    def blas_threads() -> set[int]:
        return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}

    before = blas_threads()
    seen = []
    with one_blas_thread():
        seen.append(blas_threads())
        with one_blas_thread():  # nested: one use
            seen.append(blas_threads())
        seen.append(blas_threads())
    assert seen == [{1}, {1}, {1}] and blas_threads() == before


def test_an_input_output_fit_is_the_same_to_the_bit_whatever_the_threads(duffing_map):
    """A cubic of four states (90 parameters, four windows of 600 samples) fitted under
    one and under two BLAS threads and one and two kernel threads. With the caller's
    BLAS, the wide matrix-vector products and the damped solves differ in their last bits
    between one and two threads, and so did the models (by 3.8e-10 after ten
    iterations: the code before `one_blas_thread`)."""
    numba = pytest.importorskip("numba", reason="the kernel's threads need numba (taylorid[fast])")
    rng = np.random.default_rng(4)
    u = rng.uniform(-0.6, 0.6, 2000)
    y = duffing_map(u) + 0.003 * rng.normal(size=len(u))
    thetas = []
    cores = numba.get_num_threads()
    try:
        for n in (1, 2):
            numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
            with threadpool_limits(limits=n, user_api="blas"), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                model = TaylorIOModel(
                    n_states=4, max_iter=10, nonlinear_output=False, branches=None,
                    hysteresis=False, prune=False,
                ).fit(u, y)  # fmt: skip
            thetas.append(model.theta_)
    finally:
        numba.set_num_threads(cores)
    assert thetas[0].shape == thetas[1].shape and np.array_equal(thetas[0], thetas[1])
