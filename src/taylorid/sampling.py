"""Sample selection: which rows of the basis enter the regression.

The paper builds a square matrix ``A`` from ``L`` samples and observes that
the result depends on which samples are taken (start, spacing, random picks)
and that ``|det A|`` should be as large as possible. It gives no algorithm;
`d_optimal` is one: it maximises ``log|det|`` of the selected rows.

All functions return sorted 0-based sample indices.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg as sla

from ._linalg import numerical_rank
from .exceptions import DataError, SingularMatrixError

__all__ = ["contiguous", "d_optimal", "log10_abs_det", "random"]


def contiguous(n_samples: int, n_select: int, start: int = 0, spacing: int = 1) -> np.ndarray:
    """Every ``spacing``-th sample from ``start`` (0-based): the paper's Start and Sa.

    The paper's ``Start=1`` is ``start=0`` here.

    Examples
    --------
    >>> contiguous(100, 4, start=10, spacing=5)
    array([10, 15, 20, 25])
    """
    n_samples, n_select, start, spacing = int(n_samples), int(n_select), int(start), int(spacing)
    if n_select < 1:
        raise ValueError(f"n_select must be at least 1, got {n_select}.")
    if start < 0:
        raise ValueError(f"start must be >= 0 (0-based), got {start}.")
    if spacing < 1:
        raise ValueError(f"spacing must be >= 1, got {spacing}.")
    last = start + spacing * (n_select - 1)
    if last >= n_samples:
        raise DataError(
            f"contiguous selection of {n_select} samples from start={start} with "
            f"spacing={spacing} needs {last + 1} samples, but there are {n_samples}."
        )
    return start + spacing * np.arange(n_select)


def random(n_samples: int, n_select: int, seed: Any = None) -> np.ndarray:
    """``n_select`` distinct samples drawn uniformly at random (seeded).

    Examples
    --------
    >>> idx = random(1000, 62, seed=0)
    >>> idx.shape, bool(np.all(np.diff(idx) > 0))
    ((62,), True)
    """
    n_samples, n_select = int(n_samples), int(n_select)
    if not 1 <= n_select <= n_samples:
        raise DataError(f"Cannot draw {n_select} distinct samples from {n_samples}.")
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(n_samples, size=n_select, replace=False))


def log10_abs_det(theta: np.ndarray, idx: np.ndarray, *, scaled: bool = True) -> float:
    """``log10 sqrt(det(A^T A))`` of the selected rows ``A = theta[idx]``.

    For a square ``A`` this is ``log10|det A|``, the figure the paper prints
    as ``|A|`` (and which underflows when computed as a plain determinant).
    With ``scaled``, the columns of ``theta`` are first scaled to unit norm
    over all samples, which makes the figure independent of units.
    """
    A = np.asarray(theta)[np.asarray(idx)]
    if scaled:
        A = A / _column_norms(theta)
    if A.shape[0] == A.shape[1]:
        sign, logdet = np.linalg.slogdet(A)
        return float(logdet / np.log(10)) if sign != 0 else float("-inf")
    sign, logdet = np.linalg.slogdet(A.T @ A)
    return float(0.5 * logdet / np.log(10)) if sign > 0 else float("-inf")


def _column_norms(theta: np.ndarray, chunk: int = 262_144) -> np.ndarray:
    sq = np.zeros(theta.shape[1])
    for s in range(0, theta.shape[0], chunk):
        block = np.asarray(theta[s : s + chunk], dtype=np.float64)
        sq += np.einsum("ij,ij->j", block, block)
    norms = np.sqrt(sq)
    norms[norms == 0] = 1.0
    return norms


def d_optimal(
    theta: Any,
    n_select: int | None = None,
    seed: Any = None,
    *,
    tol: float = 1e-6,
    max_iter: int | None = None,
    max_candidates: int = 200_000,
) -> np.ndarray:
    """Rows of ``theta`` that (locally) maximise ``log|det|`` of the selection.

    For ``n_select == L`` (the paper's square ``A``): start from the first ``L``
    pivots of a column-pivoted QR of ``theta^T`` (a greedy volume maximiser),
    then exchange rows as ``maxvol`` does (Goreinov et al. 2010): with
    ``B = theta A^{-1}``, an entry ``|B[i, j]| > 1`` means that putting sample
    ``i`` in place of the ``j``-th selected one multiplies ``|det A|`` by
    ``|B[i, j]|``; swap while the best gain exceeds ``1 + tol``.
    For ``n_select > L``, rows with the largest leverage are added greedily
    (each multiplies ``det(A^T A)`` by ``1 + leverage``), then Fedorov
    exchanges swap the lowest-leverage selected row for the best candidate
    while that raises the determinant by more than ``tol`` (relative).

    Columns are scaled to unit norm first; this does not change which rows
    are optimal (it multiplies every determinant by the same factor) but keeps
    the arithmetic well scaled. More than ``max_candidates`` rows are first
    screened chunk by chunk (the best ``n_select`` of each chunk), and the
    exchange runs on the union, so memory stays ``O(max_candidates x L)``
    (each chunk nominates ``max(n_select, 4 L)`` rows).

    Parameters
    ----------
    theta : array_like of shape (N, L)
        The basis evaluated on all candidate samples (an array or a memory map).
    n_select : int, optional
        Number of samples; default ``L``.
    seed : int or Generator, optional
        ``None`` (default) starts from the pivoted QR, deterministically. A
        seed starts from a random nonsingular subset instead (for restarts).
    tol : float
        Relative gain below which exchanges stop.
    max_iter : int, optional
        Exchange limit; default ``100 * n_select``.
    max_candidates : int
        Above this many rows, pre-screen in chunks of this size.

    Returns
    -------
    ndarray of int
        Sorted sample indices.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> theta = rng.standard_normal((2000, 10))
    >>> idx = d_optimal(theta)
    >>> bool(log10_abs_det(theta, idx) > log10_abs_det(theta, random(2000, 10, seed=0)))
    True
    """
    n_rows, L = theta.shape
    n_select = L if n_select is None else int(n_select)
    if n_select < L:
        raise DataError(
            "d_optimal needs at least as many samples as basis columns: "
            f"n_select={n_select} < L={L}."
        )
    if n_select > n_rows:
        raise DataError(f"Cannot select {n_select} samples from {n_rows} candidates.")
    norms = _column_norms(theta)
    if n_rows > max_candidates:
        # Each chunk nominates its own D-optimal rows (more than needed, so that
        # rows good only in combination with other chunks survive the screen).
        n_keep = max(n_select, 4 * L)
        keep = []
        for s in range(0, n_rows, max_candidates):
            block = np.asarray(theta[s : s + max_candidates], dtype=np.float64) / norms
            if block.shape[0] <= n_keep:
                keep.append(s + np.arange(block.shape[0]))
                continue
            try:
                keep.append(s + _d_optimal_dense(block, n_keep, None, tol, max_iter))
            except SingularMatrixError:
                # A chunk may be degenerate (a signal at rest); others carry the rank.
                keep.append(s + _qr_pivots(block, min(n_keep, block.shape[0])))
        cand = np.unique(np.concatenate(keep))
        block = np.asarray(theta[cand], dtype=np.float64) / norms
        return np.sort(cand[_d_optimal_dense(block, n_select, seed, tol, max_iter)])
    A = np.asarray(theta, dtype=np.float64) / norms
    return np.sort(_d_optimal_dense(A, n_select, seed, tol, max_iter))


def _qr_pivots(A: np.ndarray, k: int) -> np.ndarray:
    _, piv = sla.qr(A.T, mode="r", pivoting=True)
    return piv[:k]


def _d_optimal_dense(
    A: np.ndarray, n_select: int, seed: Any, tol: float, max_iter: int | None
) -> np.ndarray:
    N, L = A.shape
    max_iter = 100 * n_select if max_iter is None else int(max_iter)
    R, piv = sla.qr(A.T, mode="r", pivoting=True)
    diag = np.abs(np.diag(R))
    rank = numerical_rank(diag, N, L)
    if rank < L:
        raise SingularMatrixError(
            f"The basis has numerical rank {rank} < L = {L} over all {N} candidate samples, "
            f"so every selection of samples is singular. Excite the system more (a richer "
            f"input), or drop basis terms (fewer degrees)."
        )
    sel = piv[:L].copy()
    if seed is not None:
        rng = np.random.default_rng(seed)
        trial = rng.choice(N, size=L, replace=False)
        if np.linalg.matrix_rank(A[trial]) == L:
            sel = trial
    # --- square exchange (maxvol)
    B = sla.solve(A[sel].T, A.T).T  # B = A @ inv(A[sel])
    for it in range(max_iter):
        flat = int(np.argmax(np.abs(B)))
        i, j = divmod(flat, L)
        gain = abs(B[i, j])
        if gain <= 1.0 + tol:
            break
        sel[j] = i
        bi = B[i, :].copy()
        bi[j] -= 1.0
        B -= np.outer(B[:, j], bi / B[i, j])
        if (it + 1) % L == 0:  # refresh against accumulated rounding
            B = sla.solve(A[sel].T, A.T).T
    if n_select == L:
        return sel
    return _grow_and_exchange(A, sel, n_select, tol, max_iter)


def _grow_and_exchange(
    A: np.ndarray, sel: np.ndarray, n_select: int, tol: float, max_iter: int
) -> np.ndarray:
    """Greedy leverage additions, then Fedorov exchanges, on det(A_S^T A_S)."""
    N, _ = A.shape
    chosen = np.zeros(N, dtype=bool)
    chosen[sel] = True
    sel_list = list(sel)
    C = np.linalg.inv(A[sel].T @ A[sel])  # small L x L, well scaled after maxvol
    M = A @ C
    lev = np.einsum("ij,ij->i", M, A)
    while len(sel_list) < n_select:
        cand = np.where(chosen, -np.inf, lev)
        i = int(np.argmax(cand))
        a = M[i].copy()
        denom = 1.0 + lev[i]
        proj = A @ a
        M -= np.outer(proj, a) / denom
        lev -= proj**2 / denom
        C -= np.outer(a, a) / denom
        chosen[i] = True
        sel_list.append(i)
    sel_arr = np.array(sel_list)
    for _ in range(max_iter):
        lev_sel = lev[sel_arr]
        pos = int(np.argmin(lev_sel))
        k = int(sel_arr[pos])
        d_k = lev[k]
        d_ik = M @ A[k]
        ratio = (1.0 + lev) * (1.0 - d_k) + d_ik**2
        ratio[chosen] = -np.inf
        i = int(np.argmax(ratio))
        if ratio[i] <= 1.0 + tol:
            break
        sel_arr[pos] = i
        chosen[k], chosen[i] = False, True
        As = A[sel_arr]
        C = np.linalg.inv(As.T @ As)
        M = A @ C
        lev = np.einsum("ij,ij->i", M, A)
    return sel_arr
