"""Standard errors of an input-output model's parameters, from the Gauss-Newton matrix.

At the optimum of the simulation error ``V(theta) = |y - y_sim(theta)|^2`` the
covariance of the estimate is, to first order, ``sigma^2 (J'J)^-1`` with ``J`` the
exact sensitivity of the simulated outputs to the parameters and ``sigma^2`` the
residual variance (Ljung, *System Identification*, 9.2). `parameter_uncertainty`
forms ``J'J`` over the estimation records without holding ``J``: each record's free
run (from the model's own initial-state estimate) is cut into windows of `WINDOW`
samples, each window started from the free run's state at its start and simulated
with its sensitivities, in batches that bound memory (`BATCH_FLOATS`). Across a
window's start the sensitivity of the earlier samples is dropped, which for a stable
model is a truncation far below the estimate's own spread.

The columns are scaled to unit norm before the inverse, which is a pseudo-inverse
on the numerical range (eigenvalues above `RCOND` times the largest). A latent
state's coordinates are not determined by data (any change of coordinates gives the
same outputs), so ``J'J`` is singular along those directions; the pseudo-inverse
leaves them out, as PNLSS's covariance does, and ``rank`` counts the directions the
data determine. A parameter whose column is zero gets an infinite standard error.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..simulation._windows import simulate_windows

__all__ = ["BATCH_FLOATS", "RCOND", "WINDOW", "parameter_uncertainty"]

#: Samples per window of the sensitivity pass.
WINDOW = 1000

#: Largest Jacobian batch, in floats (32 MB).
BATCH_FLOATS = 4_000_000

#: Eigenvalues of the scaled J'J below this share of the largest are taken as zero.
RCOND = 1e-10


def _gram(form: Any, theta: np.ndarray, U: np.ndarray, xs: np.ndarray, P: int) -> np.ndarray:
    """``J'J`` of one record's free run, by windows started from its states ``xs`` (K, n)."""
    K = len(U)
    L = min(WINDOW, K)
    full = np.arange(0, K - L + 1, L)
    pieces = [
        (full[b : b + max(1, BATCH_FLOATS // (L * form.p * P))], L)
        for b in range(0, len(full), max(1, BATCH_FLOATS // (L * form.p * P)))
    ]
    rest = K - (full[-1] + L)
    if rest:
        pieces.append((np.array([K - rest]), rest))
    out = np.zeros((P, P))
    for starts, n in pieces:
        ub = np.stack([U[i : i + n] for i in starts])
        _, dy, _ = simulate_windows(form, theta, xs[starts], ub, sensitivities=True)
        J = dy.reshape(-1, P)
        out += J.T @ J
    return out


def parameter_uncertainty(
    system: Any, records: list, effective: float | None = None
) -> dict[str, Any]:
    """``stderr`` (per parameter, scaled coordinates; ``None`` for one the data do not
    determine), ``sigma2``, ``rank``, ``condition``.

    ``records`` are scaled ``(u, y)`` records; ``effective`` is the fit's effective
    number of parameters (its degrees of freedom), default the parameter count.
    """
    form, theta = system.structure, np.asarray(system.theta, dtype=float)
    P = len(theta)
    JtJ = np.zeros((P, P))
    sse, count = 0.0, 0
    for rec in records:
        U, Y = rec.u, rec.y
        K = len(Y)
        w = min(max(system.min_init_window, 1), K)
        x0 = system.initial_state_estimator.estimate(form, theta, U, Y, w)
        with np.errstate(all="ignore"):
            ys, _, xs = simulate_windows(form, theta, x0[None], U[None], states=True)
        if not np.all(np.isfinite(ys)):
            return {"stderr": None, "reason": "the free run of the estimation record diverges"}
        sse += float(np.sum((Y - ys[0]) ** 2))
        count += Y.size
        JtJ += _gram(form, theta, U, xs[0], P)
    dof = count - (P if effective is None else float(effective))
    if dof <= 0:
        return {"stderr": None, "reason": f"{count} residuals leave no degrees of freedom"}
    sigma2 = sse / dof
    d = np.sqrt(np.maximum(np.diag(JtJ), 0.0))
    ok = d > 0
    scale = np.where(ok, d, 1.0)
    M = JtJ / np.outer(scale, scale)
    vals, vecs = np.linalg.eigh(M)
    top = float(vals[-1]) if len(vals) else 0.0
    keep = vals > RCOND * top
    inv = (vecs[:, keep] / vals[keep]) @ vecs[:, keep].T
    var = np.diag(inv) / scale**2 * sigma2
    stderr = np.where(ok, np.sqrt(np.maximum(var, 0.0)), np.inf)
    return {
        "stderr": [float(v) if np.isfinite(v) else None for v in stderr],  # a file holds no inf
        "sigma2": sigma2,
        "rank": int(keep.sum()),
        "condition": float(top / vals[keep][0]) if keep.any() else float("inf"),
        "residuals": count,
    }
