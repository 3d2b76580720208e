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
from scipy.linalg.blas import dsyrk

from ..exceptions import DataError, SingularMatrixError
from ..utils._linalg import numerical_rank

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
    max_candidates: int = 65_536,
) -> np.ndarray:
    """Rows of ``theta`` that (locally) maximise ``log|det|`` of the selection.

    For ``n_select == L`` (the paper's square ``A``): a greedy volume
    maximiser (column-pivoted QR of the candidates' transpose) starts, then
    rows are exchanged as ``maxvol`` does (Goreinov et al. 2010): with
    ``B = theta A^{-1}``, an entry ``|B[i, j]| > 1`` means that putting sample
    ``i`` in place of the ``j``-th selected one multiplies ``|det A|`` by
    ``|B[i, j]|``; swap while the best gain exceeds ``1 + tol``, each swap a
    rank-one update of ``B``. For ``n_select > L``, rows with the largest
    leverage are added greedily (each multiplies ``det(A^T A)`` by
    ``1 + leverage``), then Fedorov exchanges swap the lowest-leverage selected
    row for the best candidate while that raises the determinant by more than
    ``tol`` (relative).

    The exchange runs on candidates, not on all rows: the rows of largest
    leverage (from one pass for the Gram matrix and one for the leverages),
    at least ``20 L``. Then one pass over all rows checks the result: rows
    that would still raise the determinant by more than ``tol`` join the
    candidates and the exchange goes on, so the result is the same kind of
    local optimum over all rows as an exchange on all of them, at the cost of
    a few passes (about one Householder QR of ``theta`` in all). Every pass
    reads ``max_candidates`` rows at a time, so memory is
    ``O(max_candidates x L)`` beyond ``theta`` (which may be a memory map).
    Columns are scaled to unit norm first; this does not change which rows
    are optimal but keeps the arithmetic well scaled.

    Parameters
    ----------
    theta : array_like of shape (N, L)
        The basis evaluated on all candidate samples (an array or a memory map).
    n_select : int, optional
        Number of samples; default ``L``.
    seed : int or Generator, optional
        ``None`` (default) starts from the greedy pivoted QR, deterministically.
        A seed starts from a random nonsingular subset instead (for restarts).
    tol : float
        Relative gain below which exchanges stop.
    max_iter : int, optional
        Exchange limit per round; default ``100 * n_select``.
    max_candidates : int
        Rows read at a time by each pass.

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
    chunk = max(int(max_candidates), L)
    max_iter = 100 * n_select if max_iter is None else int(max_iter)
    G = _gram(theta, chunk)
    norms = np.sqrt(np.maximum(np.diag(G), 0.0))
    norms[norms == 0] = 1.0
    Gs = G / np.outer(norms, norms)
    # Leverages only screen candidates, so a ridge that keeps the factor defined is harmless.
    C = sla.cholesky(Gs + 1e-10 * np.eye(L), lower=True, check_finite=False)

    def leverage(M: np.ndarray) -> np.ndarray:
        W = sla.solve_triangular(C, M.T, lower=True, check_finite=False)
        return np.einsum("ij,ij->j", W, W)

    n_cand = min(n_rows, max(20 * L, 2 * n_select, 2000))
    cand = np.sort(_top_rows(theta, norms, leverage, n_cand, chunk)[0])
    sel = None
    if seed is not None:
        rng = np.random.default_rng(seed)
        trial = rng.choice(n_rows, size=L, replace=False)
        if np.linalg.matrix_rank(_scaled(theta, trial, norms)) == L:
            sel, cand = trial, np.union1d(cand, trial)
    for _ in range(50):
        A = _scaled(theta, cand, norms)
        if sel is None:
            try:
                local = _greedy(A, L, n_rows)
            except SingularMatrixError:
                # Rank lost among the candidates (it may be carried by rows of small
                # leverage): widen to every row if that fits, else say so.
                if cand.size == n_rows or n_rows * L * 8 > _DENSE_BYTES:
                    raise
                cand = np.arange(n_rows)
                continue
        else:
            local = np.searchsorted(cand, sel)
        local = _exchange(A, local, n_select, tol, max_iter)
        sel = cand[local]
        new = _improving_rows(theta, norms, sel, n_select, tol, n_cand, chunk)
        new = np.setdiff1d(new, cand)
        if new.size == 0:
            break
        cand = np.union1d(cand, new)
    return np.sort(sel)


_DENSE_BYTES = 2 << 30  # all rows at once, only to settle a rank question


def _gram(theta: Any, chunk: int) -> np.ndarray:
    G = np.zeros((theta.shape[1], theta.shape[1]))
    for s in range(0, theta.shape[0], chunk):
        M = np.asarray(theta[s : s + chunk], dtype=np.float64)
        G += dsyrk(1.0, M.T, trans=0, lower=0)  # M is C-ordered: M.T is a Fortran view
    return np.triu(G) + np.triu(G, 1).T


def _scaled(theta: Any, idx: np.ndarray, norms: np.ndarray) -> np.ndarray:
    return np.asarray(theta[np.asarray(idx)], dtype=np.float64) / norms


def _top_rows(
    theta: Any, norms: np.ndarray, score: Any, k: int, chunk: int
) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` rows of largest ``score(rows)``, one chunk of rows at a time."""
    best_i = np.empty(0, dtype=np.intp)
    best_s = np.empty(0)
    for s in range(0, theta.shape[0], chunk):
        sc = score(np.asarray(theta[s : s + chunk], dtype=np.float64) / norms)
        best_i = np.concatenate([best_i, np.arange(s, s + sc.shape[0])])
        best_s = np.concatenate([best_s, sc])
        if best_s.shape[0] > k:
            keep = np.argpartition(best_s, -k)[-k:]
            best_i, best_s = best_i[keep], best_s[keep]
    return best_i, best_s


def _improving_rows(
    theta: Any, norms: np.ndarray, sel: np.ndarray, n_select: int, tol: float, k: int, chunk: int
) -> np.ndarray:
    """Rows outside a selection that one exchange would still improve (at most ``k``)."""
    As = _scaled(theta, sel, norms)
    if n_select == As.shape[1]:
        lu = sla.lu_factor(As.T, check_finite=False)

        def gain(M: np.ndarray) -> np.ndarray:  # max_j |B_ij|, B = M As^-1
            return np.max(np.abs(sla.lu_solve(lu, M.T, check_finite=False)), axis=0)

        idx, g = _top_rows(theta, norms, gain, k, chunk)
        return idx[g > 1.0 + tol]
    C = sla.cholesky(As.T @ As, lower=True, check_finite=False)

    def lev(M: np.ndarray) -> np.ndarray:
        W = sla.solve_triangular(C, M.T, lower=True, check_finite=False)
        return np.einsum("ij,ij->j", W, W)

    lev_sel = lev(As)
    idx, d = _top_rows(theta, norms, lev, k, chunk)
    return idx[d > lev_sel.min() * (1.0 + tol)]


def _greedy(A: np.ndarray, L: int, n_all: int) -> np.ndarray:
    """The first ``L`` pivots of a column-pivoted QR of ``A^T``; refuses a rank-deficient ``A``."""
    R, piv = sla.qr(A.T, mode="r", pivoting=True, check_finite=False)
    rank = numerical_rank(np.abs(np.diag(R)), A.shape[0], L)
    if rank < L:
        raise SingularMatrixError(
            f"The basis has numerical rank {rank} < L = {L} over its {A.shape[0]} candidate "
            f"samples of largest leverage (of {n_all}), so every selection of samples is "
            f"singular. Excite the system more (a richer input), or drop basis terms "
            f"(fewer degrees)."
        )
    return piv[:L].copy()


def _exchange(
    A: np.ndarray, sel: np.ndarray, n_select: int, tol: float, max_iter: int
) -> np.ndarray:
    """``maxvol`` from the square selection ``sel``, then growth to ``n_select`` rows."""
    L = A.shape[1]
    sel = np.array(sel, dtype=np.intp)
    if sel.size > L:  # a later round: resume the Fedorov exchanges
        return _grow_and_exchange(A, sel, n_select, tol, max_iter)
    B = sla.solve(A[sel].T, A.T, check_finite=False).T  # B = A @ inv(A[sel])
    for it in range(max_iter):
        flat = int(np.argmax(np.abs(B)))
        i, j = divmod(flat, L)
        if abs(B[i, j]) <= 1.0 + tol:
            break
        sel[j] = i
        bi = B[i, :].copy()
        bi[j] -= 1.0
        B -= np.outer(B[:, j], bi / B[i, j])
        if (it + 1) % L == 0:  # refresh against accumulated rounding
            B = sla.solve(A[sel].T, A.T, check_finite=False).T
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
