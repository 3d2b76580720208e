"""Least squares over row blocks that are never held all at once: serial, threaded, or Dask.

A block is ``M = [Theta | B]``, the basis of some rows next to their
targets. Every pass is a map over blocks and an associative reduce, so the
same code runs over a loop, a thread pool, or a tree of Dask tasks on
whatever scheduler is active (threads, processes, a ``dask.distributed``
cluster).

The solve (`solve_blocks`):

1. one pass accumulates the Gram matrix ``M^T M`` (BLAS ``syrk``: the
   hardware floor for this problem). The column norms come from its diagonal;
   the condition number of the column-scaled basis from its eigenvalues.
2. ``cond <= 1e3``: the Cholesky solution of the normal equations is as
   accurate as QR (error ~ cond^2 eps <= 1e-10) and is returned.
3. ``1e3 < cond <= 1e7``: one more pass refines it by corrected semi-normal
   equations (``r = b - Theta x``, ``dx = (R^T R)^{-1} Theta^T r``), which
   restores QR accuracy while ``cond^2 eps`` stays below 1.
4. ``cond > 1e7`` (or ``method="qr"``): a TSQR pass, Householder QR of each
   scaled block and of stacked pairs of triangles, as stable as QR of the
   whole matrix.
"""

from __future__ import annotations

import itertools
import os
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

import numpy as np
import scipy.linalg as sla
from scipy.linalg.blas import dsyrk

from ..exceptions import DataError, SingularMatrixError
from ..utils._linalg import SolveResult, numerical_rank, solve_triangular_factor

__all__ = [
    "BlockBuffers",
    "BlockSource",
    "DaskSource",
    "SerialSource",
    "array_source",
    "solve_blocks",
    "task_rows",
]

T = TypeVar("T")

#: Thresholds on cond(scaled basis) for the normal-equation fast path.
COND_DIRECT = 1e3
COND_REFINE = 1e7


class BlockSource:
    """Row blocks of ``[Theta | B]`` that can be mapped and reduced, possibly several times."""

    n_columns: int

    def reduce(self, fn: Callable[[np.ndarray], T], combine: Callable[[T, T], T]) -> T:
        raise NotImplementedError

    def gather(self) -> np.ndarray:
        """All blocks stacked into one array, for solvers that need the whole matrix."""
        blocks = self.reduce(lambda M: [np.array(M, dtype=np.float64)], lambda a, b: a + b)
        if not blocks:
            return np.zeros((0, self.n_columns))
        return np.vstack(blocks)


class SerialSource(BlockSource):
    """Blocks from a re-callable factory, built and mapped by a small thread pool.

    ``factory()`` returns an iterator of zero-argument callables, each of which
    builds one block; building (the basis evaluation) and mapping both run in
    the pool. NumPy and BLAS release the GIL, so two threads use both cores,
    and at most ``2 * threads`` blocks are alive at once.
    """

    def __init__(
        self,
        factory: Callable[[], Iterator[Callable[[], np.ndarray]]],
        n_columns: int,
        threads: int | None = None,
    ) -> None:
        self.factory = factory
        self.n_columns = n_columns
        self.threads = threads if threads is not None else self.default_threads()

    @staticmethod
    def default_threads() -> int:
        """Threads of the pool: two, or one on a one-core machine."""
        return min(2, os.cpu_count() or 1)

    def reduce(self, fn: Callable[[np.ndarray], T], combine: Callable[[T, T], T]) -> T:
        acc: Any = None
        makers = iter(self.factory())
        head = [m for m in (next(makers, None), next(makers, None)) if m is not None]
        if self.threads <= 1 or len(head) < 2:  # one block: no pool, no thread hand-off
            for make in itertools.chain(head, makers):
                r = fn(make())
                acc = r if acc is None else combine(acc, r)
            return acc
        pool = _pool(self.threads)
        pending = []
        for make in itertools.chain(head, makers):
            pending.append(pool.submit(lambda mk=make: fn(mk())))
            if len(pending) >= 2 * self.threads:
                r = pending.pop(0).result()
                acc = r if acc is None else combine(acc, r)
        for fut in pending:
            r = fut.result()
            acc = r if acc is None else combine(acc, r)
        return acc


_POOLS: dict[int, ThreadPoolExecutor] = {}
_POOLS_LOCK = threading.Lock()


def _pool(threads: int) -> ThreadPoolExecutor:
    """A process-wide pool of ``threads`` workers, made once (thread start-up costs ~1 ms)."""
    with _POOLS_LOCK:
        pool = _POOLS.get(threads)
        if pool is None:
            pool = _POOLS[threads] = ThreadPoolExecutor(threads, thread_name_prefix="taylorid")
        return pool


#: Most bytes of the block buffer a Dask task builds its sub-blocks in (16 MiB). One
#: such buffer per worker thread, reused, beat a fresh 65,536-row block per task by
#: 20-30 % (no page faults; the block is still warm in cache for the Gram product).
TASK_BLOCK_BYTES = 1 << 24
#: Most rows of one sub-block inside a Dask task.
TASK_BLOCK_ROWS = 16_384


class BlockBuffers:
    """One reusable block buffer per thread, for sources whose blocks are reduced at once.

    A fresh block is a fresh mapping whose pages are faulted in and zeroed on
    every use; a buffer kept per thread is not. A block built in it is valid
    until its thread's next block, so it must be reduced at once (or copied).
    """

    def __init__(self) -> None:
        self._local = threading.local()

    def get(self, rows: int, width: int, capacity: int = 0) -> np.ndarray:
        """This thread's buffer as ``rows x width``, grown to ``max(rows, capacity)`` rows."""
        buf = getattr(self._local, "buf", None)
        if buf is None or buf.shape[1] != width or buf.shape[0] < rows:
            self._local.buf = None  # free the old one before the new one is made
            buf = self._local.buf = np.empty((max(rows, capacity), width))
        return buf[:rows]


#: The Dask tasks' buffers, kept by each worker thread between tasks.
_TASK_BUFFERS = BlockBuffers()


def task_rows(width: int) -> int:
    """Rows of one sub-block of a ``width``-column block inside a Dask task."""
    return int(max(256, min(TASK_BLOCK_ROWS, TASK_BLOCK_BYTES // (8 * max(width, 1)))))


class _BlockTask:
    """One Dask task: build its rows' blocks ``rows`` at a time in the thread's buffer, map
    each block at once and combine the results, so no block leaves the task.

    With ``stat`` (``(fn, combine)`` over the raw column blocks) the task
    returns ``(result, stat)``, a statistic of the raw columns read once with
    the blocks.
    """

    def __init__(
        self,
        build: Callable[..., np.ndarray],
        fn: Callable[[np.ndarray], Any],
        combine: Callable[[Any, Any], Any],
        rows: int,
        width: int,
        stat: tuple[Callable[..., Any], Callable[[Any, Any], Any]] | None = None,
    ) -> None:
        self.build, self.fn, self.combine = build, fn, combine
        self.rows, self.width, self.stat = rows, width, stat

    def __call__(self, *raw: Any) -> Any:
        rows = self.rows
        buf = _TASK_BUFFERS.get(rows, self.width)
        acc: Any = None
        for a in range(0, len(raw[0]), rows):
            r = self.fn(self.build(buf, *(np.asarray(p[a : a + rows]) for p in raw)))
            acc = r if acc is None else self.combine(acc, r)
        return acc if self.stat is None else (acc, self.stat[0](*raw))

    def combine_pair(self, a: Any, b: Any) -> Any:
        """Combine two task results (with their statistics when there are).

        A task over an empty chunk (a dataframe's empty partition) gives None.
        """

        def both(p: Any, q: Any) -> Any:
            return q if p is None else p if q is None else self.combine(p, q)

        if self.stat is None:
            return both(a, b)
        return both(a[0], b[0]), self.stat[1](a[1], b[1])


class DaskSource(BlockSource):
    """Blocks built and reduced inside Dask tasks, combined as a binary tree.

    ``inputs`` are tuples of delayed raw column blocks; ``build(buf, *raw)``
    writes one block of ``[Theta | B]`` into the front rows of ``buf`` (a
    per-thread buffer of ``rows`` rows) and returns that view. Each task
    builds its rows' blocks and maps each at once, so a block never leaves
    its task: what is in flight is the raw columns and the small mapped
    results (a Gram matrix, a triangle), and each worker thread holds one
    buffer. A mapping ``fn`` must not return a view of its block.

    ``raw_stat = (fn, combine)`` is a statistic of the raw column blocks
    (``fn(*raw)``, say the largest ``|x|``) computed by the first pass's own
    tasks, into ``raw_stat_result``: no second read of the data.
    """

    def __init__(
        self,
        inputs: list[tuple[Any, ...]],
        build: Callable[..., np.ndarray],
        n_columns: int,
        rows: int | None = None,
        raw_stat: tuple[Callable[..., Any], Callable[[Any, Any], Any]] | None = None,
    ) -> None:
        self.inputs = inputs
        self.build = build
        self.n_columns = n_columns
        self.rows = task_rows(n_columns) if rows is None else int(rows)
        self.raw_stat = raw_stat
        self.raw_stat_result: Any = None

    def reduce(self, fn: Callable[[np.ndarray], T], combine: Callable[[T, T], T]) -> T:
        import dask

        stat = self.raw_stat if self.raw_stat_result is None else None
        task = _BlockTask(self.build, fn, combine, self.rows, self.n_columns, stat)
        level = [dask.delayed(task, pure=False)(*raw) for raw in self.inputs]
        comb = dask.delayed(task.combine_pair, pure=False)
        while len(level) > 1:
            nxt = [comb(level[i], level[i + 1]) for i in range(0, len(level) - 1, 2)]
            if len(level) % 2:
                nxt.append(level[-1])
            level = nxt
        (result,) = dask.compute(level[0])
        if stat is not None:
            self.raw_stat_result, result = result[1], result[0]
        if result is None:
            raise DataError("The Dask arrays have no rows.")
        return result


def array_source(theta: np.ndarray, targets: np.ndarray, chunk: int) -> SerialSource:
    """Blocks of in-memory arrays."""
    n = theta.shape[0]

    def factory() -> Iterator[Callable[[], np.ndarray]]:
        for s in range(0, n, chunk):
            yield lambda s=s: np.hstack([theta[s : s + chunk], targets[s : s + chunk]])

    return SerialSource(factory, theta.shape[1] + targets.shape[1])


def _gram(M: np.ndarray) -> tuple[np.ndarray, int]:
    M = np.asarray(M, dtype=np.float64)
    # M is C-ordered (N x k), so M.T is a Fortran-ordered k x N view: syrk computes
    # M.T @ M (upper triangle) without a copy.
    G = dsyrk(1.0, M.T, trans=0, lower=0)
    return G, M.shape[0]


def _add(a: tuple[np.ndarray, int], b: tuple[np.ndarray, int]) -> tuple[np.ndarray, int]:
    return a[0] + b[0], a[1] + b[1]


def _qr_r(M: np.ndarray) -> np.ndarray:
    R = sla.qr(M, mode="r", overwrite_a=False, check_finite=False)[0]
    k = M.shape[1]
    if R.shape[0] < k:
        R = np.vstack([R, np.zeros((k - R.shape[0], k))])
    return R[:k]


def _stack_r(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return _qr_r(np.vstack([a, b]))


def solve_blocks(
    source: BlockSource,
    L: int,
    *,
    method: str = "auto",
) -> tuple[np.ndarray, SolveResult]:
    """Least squares ``Theta c = B`` over a block source.

    Returns the coefficients of the unit-RMS columns (divide by
    ``result.column_scale`` for the original ones) and a `SolveResult` whose
    diagnostics hold ``n_samples``, ``rank``, ``cond``, ``singular_values``,
    ``residual_norm`` and ``path`` ("normal", "normal+refine" or "tsqr").
    """
    if method not in ("auto", "qr", "normal"):
        raise ValueError(f"LeastSquares method must be 'auto', 'qr' or 'normal', got {method!r}.")
    k = source.n_columns
    G, n = source.reduce(_gram, _add)
    G = np.triu(G) + np.triu(G, 1).T
    if n < L:
        raise DataError(f"Least squares needs at least L = {L} samples, got {n}.")
    norms = np.sqrt(np.maximum(np.diag(G)[:L], 0.0))
    norms[norms == 0] = 1.0
    scale = norms / np.sqrt(n)  # unit RMS
    target_rms = np.sqrt(np.maximum(np.diag(G)[L:], 0.0) / n)
    D = np.concatenate([1.0 / scale, np.ones(k - L)])
    Gs = G * D[:, None] * D[None, :]
    A = Gs[:L, :L]
    evals = np.linalg.eigvalsh(A)
    lam_max = max(float(evals[-1]), 0.0)
    lam_min = max(float(evals[0]), 0.0)
    cond = float(np.sqrt(lam_max / lam_min)) if lam_min > 0 else float("inf")
    path = "normal"
    use_qr = method == "qr" or (method == "auto" and not cond <= COND_REFINE)
    if not use_qr:
        try:
            C = sla.cho_factor(A, lower=False, check_finite=False)
        except np.linalg.LinAlgError:
            if method == "normal":
                raise SingularMatrixError(
                    f"The normal equations are not positive definite (cond of the scaled basis "
                    f"{cond:.3g}; squared in the normal equations). Use method='auto' or 'qr'."
                ) from None
            use_qr = True
    if use_qr:
        R_aug = source.reduce(lambda M: _qr_r(np.asarray(M, dtype=np.float64) * D), _stack_r)
        coef_s, diag, cov_unit = solve_triangular_factor(R_aug, L, n)
        diag.update(path="tsqr", column_scale=scale)
        return coef_s, SolveResult(diag, cov_unit, scale, target_rms)
    Btb = Gs[:L, L:]
    coef_s = sla.cho_solve(C, Btb, check_finite=False)
    if method == "auto" and cond > COND_DIRECT:
        path = "normal+refine"
        x0 = coef_s

        def correction(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            Ms = np.asarray(M, dtype=np.float64) * D
            r = Ms[:, L:] - Ms[:, :L] @ x0
            return Ms[:, :L].T @ r, np.einsum("ij,ij->j", r, r)

        atr, rr = source.reduce(correction, lambda a, b: (a[0] + b[0], a[1] + b[1]))
        coef_s = x0 + sla.cho_solve(C, atr, check_finite=False)
        resid2 = rr - np.einsum("ij,ij->j", atr, coef_s - x0)  # ||r - Theta dx||^2, first order
    else:
        # ||b - Theta c||^2 = b^T b - c^T Theta^T b at the normal-equations solution
        resid2 = np.diag(Gs[L:, L:]) - np.einsum("ij,ij->j", Btb, coef_s)
    s = np.sqrt(np.maximum(evals[::-1], 0.0))
    cov_unit = sla.cho_solve(C, np.eye(L), check_finite=False)
    diag = {
        "n_samples": int(n),
        "n_features": L,
        "rank": numerical_rank(s, n, L),
        "cond": cond,
        "singular_values": s,
        "residual_norm": np.sqrt(np.maximum(resid2, 0.0)),
        "path": path,
        "column_scale": scale,
    }
    return coef_s, SolveResult(diag, cov_unit, scale, target_rms)
