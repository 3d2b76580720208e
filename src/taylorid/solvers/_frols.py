"""Forward regression with orthogonal least squares (FROLS) for term selection.

Billings' algorithm, as SysIdentPy's FROLS: at each step the candidate column
whose part orthogonal to the terms already chosen explains most of the
target's energy (the error reduction ratio, ERR) joins the model. The number
of terms is the minimum of an information criterion over the path (AIC by
default), or a given count. Columns are scaled to unit norm first, so ERR is
unit-free.
"""

from __future__ import annotations

import numpy as np

from ..exceptions import DataError

__all__ = ["frols"]


def frols(
    P: np.ndarray,
    y: np.ndarray,
    *,
    n_terms: int | None = None,
    max_terms: int | None = None,
    criterion: str = "aic",
    keep: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Choose columns of ``P`` (N, M) for the target ``y`` (N,).

    Parameters
    ----------
    n_terms : int, optional
        Exactly this many terms; otherwise the minimum of ``criterion``.
    max_terms : int, optional
        The longest path searched (default ``min(M, N // 10)``).
    criterion : {"aic", "bic"}
        ``N log(sigma^2) + c k`` with ``c = 2`` or ``log N``.
    keep : bool array (M,), optional
        Columns that are always in the model (chosen first, in order).

    Returns
    -------
    selected : int array
        Column indices in the order chosen.
    err : float array
        Their error reduction ratios.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> P = rng.normal(size=(500, 6)); y = 2 * P[:, 1] - P[:, 4] + 0.01 * rng.normal(size=500)
    >>> sel, err = frols(P, y, criterion="bic")
    >>> sorted(sel.tolist())
    [1, 4]
    """
    P = np.asarray(P, dtype=float)
    y = np.asarray(y, dtype=float).reshape(-1)
    N, M = P.shape
    if len(y) != N:
        raise DataError(f"frols: P has {N} rows but y has {len(y)} values.")
    if criterion not in ("aic", "bic"):
        raise DataError(f"frols: criterion must be 'aic' or 'bic', got {criterion!r}.")
    limit = min(M, max(N // 10, 1)) if max_terms is None else min(int(max_terms), M)
    if n_terms is not None:
        limit = min(int(n_terms), M)
    norms = np.linalg.norm(P, axis=0)
    W = P / np.where(norms > 0, norms, 1.0)
    yy = float(y @ y)
    if yy == 0:
        raise DataError("frols: the target is identically zero.")
    residual = y.copy()
    free = norms > 1e-12 * max(float(norms.max()), 1e-300)
    forced = [] if keep is None else [int(i) for i in np.flatnonzero(keep)]
    selected: list[int] = []
    errs: list[float] = []
    scores: list[float] = []
    c = 2.0 if criterion == "aic" else np.log(N)
    for step in range(limit):
        energy = np.einsum("ij,ij->j", W, W)
        ok = free & (energy > 1e-10)
        if not ok.any():
            break
        proj = W.T @ residual
        err = np.where(ok, proj**2 / np.where(ok, energy, 1.0), -np.inf) / yy
        j = forced[step] if step < len(forced) else int(np.argmax(err))
        if not ok[j]:
            break
        w = W[:, j] / np.sqrt(energy[j])
        residual = residual - (w @ residual) * w
        W = W - np.outer(w, w @ W)  # orthogonalise the remaining candidates
        free[j] = False
        selected.append(j)
        errs.append(float(err[j]))
        energy_left = float(residual @ residual)
        sigma2 = max(energy_left / N, 1e-300)
        scores.append(N * np.log(sigma2) + c * (step + 1))
        if energy_left <= 1e-12 * yy and step + 1 >= len(forced):
            break  # explained to rounding: further terms only fit round-off
    if n_terms is None and scores:
        best = int(np.argmin(scores)) + 1
        best = max(best, len(forced))
        selected, errs = selected[:best], errs[:best]
    return np.array(selected, dtype=np.intp), np.array(errs)
