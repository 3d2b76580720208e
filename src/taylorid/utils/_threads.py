"""Threads that do not change the arithmetic: the same model for any number of them.

A multithreaded BLAS splits the sums of a product between its threads, so ``J'J``
computed on one thread and on two differ in the last bits. Over a hundred
Levenberg-Marquardt iterations of a nonconvex fit those bits grow into another model:
Bouc-Wen's branched cubic scored a test RMSE of 4.83e-6 m with one OpenBLAS thread and
4.15e-6 m with two, on the same data and code.

So an input-output fit runs its linear algebra on one BLAS thread (`one_blas_thread`),
and the products long enough to pay for threads of their own (the Gauss-Newton sums
of a long record's windows, `gram`) are cut into row blocks of a fixed size, each
block's product on one thread, the blocks summed in their order. The blocks do not depend on
how many threads there are, so neither do the bits. The compiled simulation kernels
give each window to one thread already, which changes no arithmetic either.

Outside `one_blas_thread` nothing changes: `gram` is one BLAS product, on as many
threads as BLAS has.

Examples
--------
>>> import numpy as np
>>> J = np.random.default_rng(0).normal(size=(100_000, 3))
>>> r = np.ones(100_000)
>>> with one_blas_thread():
...     H, g = gram(J, r)
>>> bool(np.allclose(H, J.T @ J) and np.allclose(g, J.T @ r))
True
"""

from __future__ import annotations

import contextvars
import os
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager

import numpy as np

__all__ = ["GRAM_ROWS", "GRAM_SPLIT", "gram", "one_blas_thread"]

#: The rows of one block of `gram`, where a product has more than `GRAM_SPLIT` rows.
#: Measured on two cores: 100,000 x 500 (Wiener-Hammerstein's stages) 0.29 s by blocks
#: on two threads, against 0.35 s for one product on two OpenBLAS threads and 0.58 s on
#: one.
GRAM_ROWS = 16_384
#: Shorter products are one product on one thread: Silverbox's 65,000 x 40 takes 0.0047 s
#: so, against 0.0086 s on two OpenBLAS threads, and the fits of records up to this size
#: (every other benchmark, every class test) keep the arithmetic of one BLAS thread.
GRAM_SPLIT = 4 * GRAM_ROWS

_ONE: contextvars.ContextVar[bool] = contextvars.ContextVar("one_blas_thread", default=False)
_POOL: dict[int, ThreadPoolExecutor] = {}


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run the block's linear algebra on one BLAS thread (``threadpoolctl``), and let
    `gram` spread its fixed blocks over threads of its own. Nested uses are one use."""
    if _ONE.get():
        yield
        return
    from threadpoolctl import threadpool_limits

    token = _ONE.set(True)
    try:
        with threadpool_limits(limits=1, user_api="blas"):
            yield
    finally:
        _ONE.reset(token)


def _threads() -> int:
    """How many threads `gram` uses: the compiled kernel's, else the cores this process
    may run on."""
    try:
        import numba

        return int(numba.get_num_threads())
    except ImportError:
        cores = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
        return len(cores) if cores else os.cpu_count() or 1


def _pool(n: int) -> ThreadPoolExecutor:
    if n not in _POOL:
        _POOL[n] = ThreadPoolExecutor(max_workers=n, thread_name_prefix="taylorid-gram")
    return _POOL[n]


def gram(J: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(J'J, J'r)``; inside `one_blas_thread`, on one thread, or for more than
    `GRAM_SPLIT` rows by blocks of `GRAM_ROWS` rows, each on one thread, summed in their
    order: the same bits for any number of threads."""
    n = len(J)
    if not _ONE.get() or n <= GRAM_SPLIT:
        return J.T @ J, J.T @ r

    def block(a: int) -> tuple[np.ndarray, np.ndarray]:
        Jb = J[a : a + GRAM_ROWS]
        return Jb.T @ Jb, Jb.T @ r[a : a + GRAM_ROWS]

    starts = range(0, n, GRAM_ROWS)
    threads = _threads()
    parts = iter(_pool(threads).map(block, starts) if threads > 1 else map(block, starts))
    H, g = next(parts)  # more than GRAM_SPLIT rows: several blocks
    for Hb, gb in parts:  # in the blocks' order, whichever thread made each
        H += Hb
        g += gb
    return H, g
