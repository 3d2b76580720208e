"""Shared numerical kernels: column scaling, numerical rank, condition warnings, the
least-squares solution from a triangular factor, and the result every solver returns.

Ground floor: imports nothing of the package but its exceptions.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import IllConditionedWarning

__all__ = [
    "SolveResult",
    "column_scale",
    "numerical_rank",
    "solve_triangular_factor",
    "warn_condition",
    "warn_rank",
]


@dataclass
class SolveResult:
    """What a solve returns besides the coefficients.

    Attributes
    ----------
    diagnostics : dict
        Public figures: ``method``, ``n_samples``, ``n_features``, ``rank``,
        ``cond``, ``residual_norm``, ...; what model files store.
    cov_unit : ndarray (L, L) or None
        ``(Theta_s^T Theta_s)^+`` of the column-scaled basis, for standard errors.
    column_scale : ndarray (L,) or None
        RMS of each basis column over the samples used.
    target_rms : ndarray (n_targets,) or None
        RMS of each target over the samples used.
    """

    diagnostics: dict[str, Any] = field(default_factory=dict)
    cov_unit: np.ndarray | None = None
    column_scale: np.ndarray | None = None
    target_rms: np.ndarray | None = None

    def stderr(self) -> np.ndarray | None:
        """Standard errors (n_targets, L) of the unscaled coefficients, or None.

        From the residual variance on ``n_samples - rank`` degrees of freedom.
        """
        d = self.diagnostics
        if self.cov_unit is None or self.column_scale is None or "residual_norm" not in d:
            return None
        dof = d["n_samples"] - d["rank"]
        if dof <= 0:
            return None
        sigma2 = np.asarray(d["residual_norm"]) ** 2 / dof
        se = np.sqrt(np.outer(sigma2, np.clip(np.diag(self.cov_unit), 0, None)))
        return se / np.asarray(self.column_scale)[None, :]


def column_scale(theta: np.ndarray) -> np.ndarray:
    """Column RMS over the rows; zero columns get scale 1 (and show up as rank loss).

    Examples
    --------
    >>> column_scale(np.array([[3.0, 0.0], [4.0, 0.0]])).round(4).tolist()
    [3.5355, 1.0]
    """
    scale = np.sqrt(np.einsum("ij,ij->j", theta, theta) / max(theta.shape[0], 1))
    scale[~(scale > 0)] = 1.0
    return scale


def numerical_rank(s: np.ndarray, n_rows: int, n_cols: int) -> int:
    """Singular values (or |diag R|, largest first) above ``s[0] * max(N, L) * eps``.

    Examples
    --------
    >>> numerical_rank(np.array([1.0, 1e-3, 1e-17]), 100, 3)
    2
    """
    s = np.asarray(s, dtype=np.float64)
    if not s.size or not s[0] > 0:
        return 0
    return int(np.sum(s > s[0] * max(n_rows, n_cols) * np.finfo(float).eps))


def warn_condition(cond: float, limit: float, what: str, stacklevel: int = 4) -> None:
    """`IllConditionedWarning` when ``cond`` (of the column-scaled matrix) exceeds ``limit``."""
    if cond > limit:
        warnings.warn(
            f"{what} is ill-conditioned (cond = {cond:.3g} after column scaling, "
            f"above {limit:.0e}); coefficients may be inaccurate. Use fewer degrees, "
            f"a richer input, d_optimal samples, or Ridge/STLSQ.",
            IllConditionedWarning,
            stacklevel=stacklevel,
        )


def warn_rank(rank: int, L: int, cond: float, limit: float, what: str) -> None:
    """Warn on rank deficiency (minimum-norm solution), else on a large condition number."""
    if rank < L:
        warnings.warn(
            f"{what} is rank deficient (rank {rank} < {L} columns); the minimum-norm "
            f"solution is returned and some coefficients are not determined by the data.",
            IllConditionedWarning,
            stacklevel=5,
        )
    else:
        warn_condition(cond, limit, what, stacklevel=5)


def solve_triangular_factor(
    R_aug: np.ndarray, L: int, n_samples: int
) -> tuple[np.ndarray, dict[str, Any], np.ndarray]:
    """Least-squares solution from the triangular factor of ``[Theta_s | B]``.

    Returns the coefficients of the scaled columns (minimum norm if rank
    deficient), the diagnostics (``rank``, ``cond``, ``singular_values``,
    ``residual_norm``) and the unit covariance ``(Theta_s^T Theta_s)^+``.
    """
    R = R_aug[:L, :L]
    QtB = R_aug[:L, L:]
    U, s, Vt = np.linalg.svd(R)
    rank = numerical_rank(s, n_samples, L)
    keep = np.arange(s.size) < rank
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    inv_s = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
    coef_s = Vt.T @ (inv_s[:, None] * (U.T @ QtB))
    diag = {
        "n_samples": int(n_samples),
        "n_features": L,
        "rank": rank,
        "cond": cond,
        "singular_values": s,
        "residual_norm": np.linalg.norm(R_aug[L:, L:], axis=0),
    }
    return coef_s, diag, (Vt.T * inv_s**2) @ Vt
