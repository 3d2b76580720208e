"""The one linear-algebra step of every measured-state fit (`TaylorModel`): solve the state
and output equations over block sources and return the coefficients with their statistics.

(The input-output estimator's first Taylor terms are a small in-memory least squares of
their own, `taylorid.latent._taylor.lstsq_scaled`.)"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..utils._params import clone
from ._solvers import Solver
from .streaming import BlockSource

__all__ = ["FittedEquations", "solve_equations"]


@dataclass
class FittedEquations:
    """Coefficients (rows: equations; columns: basis terms) and what the solve reported."""

    coef: np.ndarray
    coef_output: np.ndarray | None
    stderr: np.ndarray | None
    stderr_output: np.ndarray | None
    column_rms: np.ndarray
    target_rms: np.ndarray
    diagnostics: dict[str, Any]


def solve_equations(
    solver: Solver,
    source: BlockSource,
    outputs: BlockSource | None,
    stats: tuple[np.ndarray, int] | None,
    n: int,
    q: int,
    L: int,
) -> FittedEquations:
    """Solve ``[theta | x-targets (| y)]`` blocks for ``n`` state and ``q`` output equations.

    ``outputs`` is the output equation's own source of ``[theta | y]`` when
    it does not share the state equation's regressors (the integral form);
    ``stats`` is then the basis's Gram matrix and row count at the samples,
    from which the column and equation RMS are computed.
    """
    coef = solver.solve_source(source, L)
    result = solver.result_
    diag = dict(result.diagnostics)
    se = result.stderr()
    coef_x, se_x = coef[:, :n], None if se is None else se[:n]
    coef_y = se_y = None
    if q and outputs is None:
        coef_y, se_y = coef[:, n:], None if se is None else se[n:]
    elif q:
        out_solver = clone(solver)
        coef_y = out_solver.solve_source(outputs, L)
        se_y = out_solver.result_.stderr()
        diag["output"] = dict(out_solver.result_.diagnostics)
    if stats is None:
        column_rms = np.asarray(result.column_scale)
        target_rms = np.asarray(result.target_rms)
    else:
        G, N = stats
        C = coef_x if coef_y is None else np.hstack([coef_x, coef_y])
        column_rms = np.sqrt(np.maximum(np.diag(G), 0.0) / N)
        target_rms = np.sqrt(np.maximum(np.einsum("lj,lk,kj->j", C, G, C), 0.0) / N)
    return FittedEquations(
        coef=np.ascontiguousarray(coef_x.T),
        coef_output=None if coef_y is None else np.ascontiguousarray(coef_y.T),
        stderr=se_x,
        stderr_output=se_y,
        column_rms=column_rms,
        target_rms=target_rms,
        diagnostics=diag,
    )
