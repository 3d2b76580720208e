"""Solvers for the coefficient vectors: ``Theta @ coef = targets``.

Every solver scales the basis columns before solving (unit RMS over the
samples it uses), so the reported condition numbers measure the geometry of
the data rather than its units, and un-scales the coefficients afterwards.
After a solve each solver holds ``result_``, a `SolveResult` (diagnostics,
unit covariance, column and target RMS), and ``diagnostics_``, its public
figures: at least ``method``, ``n_samples``, ``n_features``, ``rank`` and
``cond``.

Every solver takes a block source (`solve_source`): `LeastSquares` reduces
the blocks without holding them together; the others gather them first.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.linalg as sla

from ..design import sampling
from ..exceptions import DataError, IllConditionedWarning, SingularMatrixError
from ..utils._linalg import (
    SolveResult,
    column_scale,
    numerical_rank,
    warn_condition,
    warn_rank,
)
from ..utils._params import ParamsMixin
from ..utils._registry import Registry
from ..utils._validation import positive_int
from .streaming import BlockSource, array_source, solve_blocks

__all__ = [
    "STLSQ",
    "ExactSolver",
    "LeastSquares",
    "Ridge",
    "Solver",
    "get_solver",
    "list_solvers",
    "register_solver",
]

_LOG10 = np.log(10.0)


def _check_targets(theta: np.ndarray, targets: np.ndarray) -> np.ndarray:
    targets = np.asarray(targets, dtype=np.float64)
    if targets.ndim == 1:
        targets = targets[:, None]
    if targets.shape[0] != theta.shape[0]:
        raise DataError(
            f"Found input variables with inconsistent numbers of samples: "
            f"[basis: {theta.shape[0]}, targets: {targets.shape[0]}]."
        )
    return targets


def _rms(a: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("ij,ij->j", a, a) / max(a.shape[0], 1))


class Solver(ParamsMixin):
    """Base class. Subclasses implement ``solve(theta, targets) -> coef (L, n_targets)``.

    ``solve`` sets ``result_`` (a `SolveResult`) and ``diagnostics_``.
    """

    name: str = ""

    def solve(self, theta: np.ndarray, targets: np.ndarray) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def solve_source(self, source: BlockSource, L: int) -> np.ndarray:
        """Solve over a block source of ``[theta | targets]`` rows: gather, then `solve`."""
        M = source.gather()
        return self.solve(M[:, :L], M[:, L:])

    def _finish(self, diag: dict[str, Any], theta: np.ndarray, targets: np.ndarray, **kw) -> None:
        """Set ``result_`` and ``diagnostics_`` for a solve over in-memory ``theta``."""
        self.result_ = SolveResult(
            diag, kw.get("cov_unit"), column_scale(theta), _rms(targets) if targets.size else None
        )
        self.diagnostics_ = diag


# ---------------------------------------------------------------------------- exact
class ExactSolver(Solver):
    """The paper's method, eqs. (7)-(10): ``L`` samples, a square ``A``, one LU solve.

    Parameters
    ----------
    selection : {"d_optimal", "contiguous", "random"} or array of int
        How to choose the ``L`` samples, or the indices themselves.
    start, spacing : int
        For ``"contiguous"``: first sample (0-based; the paper's Start=1 is 0)
        and step (the paper's Sa).
    seed : int, optional
        For ``"random"`` (and the restart of ``"d_optimal"``).
    cond_limit : float
        Warn with `IllConditionedWarning` above this condition number.
    allow_singular : bool
        Solve a numerically singular ``A`` anyway (minimum-norm solution by
        SVD) with a warning instead of raising `SingularMatrixError`; this is
        what inverting ``A`` as the paper does amounts to, and the study uses
        it to show the cost.

    Notes
    -----
    ``diagnostics_`` holds ``log10_abs_det`` (``log10|det A|`` of the raw
    matrix via ``slogdet``: the figure the paper prints as ``|A|``, which
    underflows as a plain determinant), ``log10_abs_det_scaled`` (``A`` with
    each column scaled to unit norm; at most 0, which it reaches for
    orthogonal columns), ``cond`` (2-norm, scaled ``A``), ``rank`` and
    ``selection`` (the sample indices).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> theta = rng.standard_normal((500, 3))
    >>> s = ExactSolver(selection="contiguous", start=10, spacing=2)
    >>> coef = s.solve(theta, theta @ np.array([1.0, -2.0, 0.5]))
    >>> np.round(coef.ravel(), 12).tolist(), s.diagnostics_["selection"].tolist()
    ([1.0, -2.0, 0.5], [10, 12, 14])
    """

    name = "exact"

    def __init__(
        self,
        selection: str | Sequence[int] | np.ndarray = "d_optimal",
        *,
        start: int = 0,
        spacing: int = 1,
        seed: int | None = None,
        cond_limit: float = 1e10,
        allow_singular: bool = False,
    ) -> None:
        self.selection = selection
        self.start = start
        self.spacing = spacing
        self.seed = seed
        self.cond_limit = cond_limit
        self.allow_singular = allow_singular

    def select(self, theta: np.ndarray) -> np.ndarray:
        """The ``L`` sample indices this solver uses on ``theta``."""
        N, L = theta.shape
        if N < L:
            raise DataError(
                f"The exact solver needs at least L = {L} samples (one per basis column), "
                f"got {N}. Provide at least {L} samples or use fewer degrees."
            )
        sel = self.selection
        if isinstance(sel, str):
            if sel == "d_optimal":
                return sampling.d_optimal(theta, L, seed=self.seed)
            if sel == "contiguous":
                return sampling.contiguous(N, L, start=self.start, spacing=self.spacing)
            if sel == "random":
                return sampling.random(N, L, seed=self.seed)
            raise ValueError(
                f"Unknown selection {sel!r}; use 'd_optimal', 'contiguous', 'random' "
                f"or an array of {L} sample indices."
            )
        idx = np.asarray(sel)
        if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer):
            raise ValueError("selection must be a strategy name or a 1-D array of integer indices.")
        if idx.shape[0] != L:
            raise DataError(
                f"The exact solver needs exactly L = {L} sample indices, got {idx.shape[0]}."
            )
        if idx.min() < 0 or idx.max() >= N:
            raise DataError(
                f"selection indices must lie in [0, {N - 1}], got {idx.min()}..{idx.max()}."
            )
        if np.unique(idx).shape[0] != L:
            raise DataError("selection contains repeated sample indices; A would be singular.")
        return idx

    def solve(self, theta: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Solve ``A coef = targets[selection]`` for the square ``A = theta[selection]``."""
        targets = _check_targets(theta, targets)
        idx = self.select(theta)
        A = np.asarray(theta[idx], dtype=np.float64)
        L = A.shape[1]
        sign, logdet = np.linalg.slogdet(A)
        log10_det = float(logdet / _LOG10) if sign != 0 else float("-inf")
        norms = np.linalg.norm(A, axis=0)
        norms[norms == 0] = 1.0
        As = A / norms
        s = np.linalg.svd(As, compute_uv=False)
        cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
        rank = numerical_rank(s, L, L)
        sign_s, logdet_s = np.linalg.slogdet(As)
        diag = {
            "method": "exact",
            "n_samples": L,
            "n_features": L,
            "selection": np.sort(idx),
            "log10_abs_det": log10_det,
            "log10_abs_det_scaled": float(logdet_s / _LOG10) if sign_s != 0 else float("-inf"),
            "cond": cond,
            "rank": rank,
            "singular": rank < L,
        }
        self._finish(diag, theta, targets)
        if rank < L:
            msg = (
                f"The {L} x {L} matrix A of the selected samples is numerically singular "
                f"(rank {rank} < {L}, log10|det A| = {log10_det:.1f}, cond = {cond:.3g}). "
                f"Space the samples further apart (spacing), or use selection='d_optimal'."
            )
            if not self.allow_singular:
                raise SingularMatrixError(msg)
            warnings.warn(msg, IllConditionedWarning, stacklevel=3)
            coef_s = np.linalg.lstsq(As, targets[idx], rcond=L * np.finfo(float).eps)[0]
            return coef_s / norms[:, None]
        warn_condition(cond, self.cond_limit, f"The {L} x {L} matrix A of the selected samples")
        coef_s = sla.solve(As, targets[idx])
        return coef_s / norms[:, None]


# --------------------------------------------------------------------- least squares
class LeastSquares(Solver):
    """Least squares over all samples, column-scaled, with rank and condition reported.

    Parameters
    ----------
    method : {"auto", "qr", "normal"}
        ``"auto"`` (default): normal equations from one BLAS ``syrk`` pass when
        the column-scaled basis is well conditioned (cond <= 1e3), refined by
        one corrected semi-normal pass up to cond 1e7, and blockwise Householder
        QR (TSQR) beyond, so speed never costs accuracy (see
        `taylorid.streaming`). ``"qr"`` always uses TSQR; ``"normal"`` never
        refines.
    cond_limit : float
        Warn with `IllConditionedWarning` above this condition number.
    chunk_size : int
        Rows per block (memory is one block per thread).

    Notes
    -----
    ``diagnostics_`` adds ``path`` (which of the three was taken),
    ``residual_norm`` (per target), ``singular_values`` (of the scaled
    basis) and the unit covariance used for standard errors.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> theta = rng.standard_normal((1000, 3)) * [1.0, 1e3, 1e-3]
    >>> s = LeastSquares()
    >>> coef = s.solve(theta, theta @ np.array([1.0, -2.0, 0.5]))
    >>> np.allclose(coef.ravel(), [1.0, -2.0, 0.5], rtol=1e-10), s.diagnostics_["path"]
    (True, 'normal')
    """

    name = "lstsq"

    def __init__(
        self, *, method: str = "auto", cond_limit: float = 1e10, chunk_size: int = 65_536
    ) -> None:
        self.method = method
        self.cond_limit = cond_limit
        self.chunk_size = chunk_size

    def solve(self, theta: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Minimise ``||theta @ coef - targets||`` column by column."""
        targets = _check_targets(theta, targets)
        N, L = theta.shape
        if N < L:
            raise DataError(
                f"Least squares needs at least L = {L} samples (one per basis column), got {N}."
            )
        chunk = positive_int(self.chunk_size, "LeastSquares.chunk_size")
        return self.solve_source(array_source(theta, targets, chunk), L)

    def solve_source(self, source: BlockSource, L: int) -> np.ndarray:
        """Solve over a `taylorid.streaming.BlockSource` without holding the blocks together."""
        coef_s, result = solve_blocks(source, L, method=self.method)
        diag = result.diagnostics
        diag["method"] = "lstsq"
        warn_rank(diag["rank"], L, diag["cond"], self.cond_limit, "The basis")
        self.result_, self.diagnostics_ = result, diag
        return coef_s / result.column_scale[:, None]


class Ridge(Solver):
    """Ridge regression on unit-RMS columns: minimise ``mean(r^2) + alpha * ||c_s||^2``.

    ``c_s`` are the coefficients of the scaled columns, so ``alpha`` does not
    depend on units. Solved by the SVD of the scaled basis.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> theta = rng.standard_normal((200, 2))
    >>> y = theta @ np.array([1.0, 1.0])
    >>> small = Ridge(alpha=1e-12).solve(theta, y).ravel()
    >>> big = Ridge(alpha=10.0).solve(theta, y).ravel()
    >>> bool(np.allclose(small, 1.0) and np.all(np.abs(big) < 0.2))
    True
    """

    name = "ridge"

    def __init__(self, alpha: float = 1e-6, *, cond_limit: float = 1e10) -> None:
        self.alpha = alpha
        self.cond_limit = cond_limit

    def solve(self, theta: np.ndarray, targets: np.ndarray) -> np.ndarray:
        targets = _check_targets(theta, targets)
        alpha = float(self.alpha)
        if not (alpha >= 0 and np.isfinite(alpha)):
            raise ValueError(f"Ridge alpha must be a non-negative number, got {self.alpha!r}.")
        N, L = theta.shape
        scale = column_scale(theta)
        U, s, Vt = sla.svd(theta / scale, full_matrices=False, check_finite=False)
        filt = s / (s**2 + alpha * N)
        coef_s = Vt.T @ (filt[:, None] * (U.T @ targets))
        resid = np.linalg.norm(targets - (theta / scale) @ coef_s, axis=0)
        cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
        diag = {
            "method": "ridge",
            "alpha": alpha,
            "n_samples": N,
            "n_features": L,
            "rank": numerical_rank(s, N, L),
            "cond": cond,
            "cond_regularised": float((s[0] ** 2 + alpha * N) / (s[-1] ** 2 + alpha * N)) ** 0.5,
            "singular_values": s,
            "residual_norm": resid,
            "column_scale": scale,
        }
        self._finish(diag, theta, targets)
        return coef_s / scale[:, None]


class STLSQ(Solver):
    """Sequentially thresholded least squares (Brunton et al. 2016), for sparse models.

    Repeatedly solves (ridge with ``alpha``) on the active terms and drops each
    term whose RMS contribution to a target, ``|c_j| * rms(theta_j)``, is below
    ``threshold * rms(target)``. The threshold is therefore relative and
    unit-free: ``0.01`` drops terms that contribute less than 1 % of the
    signal.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> theta = rng.standard_normal((500, 4))
    >>> y = theta @ np.array([1.0, 0.0, -2.0, 0.0]) + 1e-3 * rng.standard_normal(500)
    >>> np.flatnonzero(STLSQ(threshold=0.05).solve(theta, y)).tolist()
    [0, 2]
    """

    name = "stlsq"

    def __init__(self, threshold: float = 0.01, alpha: float = 0.0, *, max_iter: int = 25) -> None:
        self.threshold = threshold
        self.alpha = alpha
        self.max_iter = max_iter

    def solve(self, theta: np.ndarray, targets: np.ndarray) -> np.ndarray:
        targets = _check_targets(theta, targets)
        if not float(self.threshold) >= 0:
            raise ValueError(f"STLSQ threshold must be >= 0, got {self.threshold!r}.")
        N, L = theta.shape
        scale = column_scale(theta)
        Ts = theta / scale
        coef = np.zeros((L, targets.shape[1]))
        active_all = np.zeros((L, targets.shape[1]), dtype=bool)
        n_iter = 0
        for t in range(targets.shape[1]):
            b = targets[:, t]
            rms_b = float(np.sqrt(np.mean(b**2))) or 1.0
            active = np.ones(L, dtype=bool)
            c = np.zeros(L)
            for it in range(int(self.max_iter)):
                n_iter = max(n_iter, it + 1)
                c[:] = 0.0
                if active.any():
                    c[active] = _ridge_lstsq(Ts[:, active], b, float(self.alpha))
                new = active & (np.abs(c) >= float(self.threshold) * rms_b)
                if np.array_equal(new, active):
                    break
                active = new
            c[~active] = 0.0
            coef[:, t] = c
            active_all[:, t] = active
        resid = np.linalg.norm(targets - Ts @ coef, axis=0)
        s = np.linalg.svd(Ts, compute_uv=False)
        diag = {
            "method": "stlsq",
            "threshold": float(self.threshold),
            "n_samples": N,
            "n_features": L,
            "rank": numerical_rank(s, N, L),
            "cond": float(s[0] / s[-1]) if s[-1] > 0 else float("inf"),
            "n_active": active_all.sum(axis=0),
            "n_iter": n_iter,
            "residual_norm": resid,
            "column_scale": scale,
        }
        self._finish(diag, theta, targets)
        return coef / scale[:, None]


def _ridge_lstsq(A: np.ndarray, b: np.ndarray, alpha: float) -> np.ndarray:
    if alpha == 0.0:
        return sla.lstsq(A, b, check_finite=False)[0]
    n = A.shape[0]
    aug = np.vstack([A, np.sqrt(alpha * n) * np.eye(A.shape[1])])
    return sla.lstsq(aug, np.concatenate([b, np.zeros(A.shape[1])]), check_finite=False)[0]


def _check_solver(name: str, cls: Any) -> None:
    if not (isinstance(cls, type) and issubclass(cls, Solver)):
        raise TypeError(f"register_solver({name!r}, ...) takes a Solver subclass, got {cls!r}.")
    try:
        cls()
    except Exception as exc:  # a solver is built from its defaults by name
        raise TypeError(
            f"register_solver({name!r}, ...): {cls.__name__}() must build from its defaults "
            f"({type(exc).__name__}: {str(exc)[:80]})."
        ) from None


_SOLVERS: Registry[type[Solver]] = Registry("solver", check=_check_solver)


def register_solver(name: str, cls: type[Solver], *, replace: bool = False) -> type[Solver]:
    """Register a `Solver` subclass under ``name`` for `get_solver` and ``--solver``.

    A built-in name (``lstsq``, ``ridge``...) is replaced only with ``replace=True``.

    Examples
    --------
    >>> class Nnls(Ridge): ...
    >>> register_solver("nnls-demo", Nnls) is Nnls
    True
    """
    return _SOLVERS.add(name, cls, replace=replace)


def list_solvers() -> list[str]:
    """The registered solver names, sorted."""
    return sorted(_SOLVERS)


for _name, _cls in (
    ("lstsq", LeastSquares),
    ("exact", ExactSolver),
    ("ridge", Ridge),
    ("stlsq", STLSQ),
):
    _SOLVERS.add(_name, _cls, builtin=True)


def get_solver(name: str | Solver, **params: Any) -> Solver:
    """A solver by registry name (``lstsq``, ``exact``, ``ridge``, ``stlsq``) or as given.

    Examples
    --------
    >>> get_solver("ridge", alpha=0.1)
    Ridge(alpha=0.1)
    """
    if isinstance(name, Solver):
        return name
    try:
        cls = _SOLVERS[name]
    except KeyError:
        raise ValueError(f"Unknown solver {name!r}; choose one of {sorted(_SOLVERS)}.") from None
    return cls(**params)
