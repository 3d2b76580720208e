"""Assessment of a fitted `TaylorModel` on a trajectory: one-step and free-run figures.

`validate` compares the model's one-step predictions (derivatives, or next
states in discrete time, as its formulation defines them) and its free-run
simulation with the measurements, per state; `ValidationReport` holds the
rows and the simulations they came from.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from . import metrics
from ._validation import as_2d, check_is_fitted, check_time
from .exceptions import DataError
from .simulation import SimulationResult

if TYPE_CHECKING:
    from .model import TaylorModel

__all__ = ["ValidationReport", "validate"]


def validate(
    model: TaylorModel,
    x: Any,
    u: Any = None,
    t: Any = None,
    x_dot: Any = None,
    **simulate_kwargs: Any,
) -> ValidationReport:
    """One-step and free-run NRMSE, RMSE and fit % per state of ``model`` on ``x``.

    NRMSE is normalised by the standard deviation of the measured signal.
    Several experiments (lists) give one row per state and experiment, each
    simulated from its own initial state.
    """
    check_is_fitted(model)
    if isinstance(x, list | tuple):
        n_exp = len(x)

        def nth(v: Any, k: int) -> Any:
            if v is None or (not isinstance(v, list | tuple) and np.ndim(v) == 0):
                return v
            if not isinstance(v, list | tuple) or len(v) != n_exp:
                raise DataError(
                    f"x is a list of {n_exp} experiments; pass lists for u, t, x_dot too."
                )
            return v[k]

        reports = [
            validate(model, x[k], nth(u, k), nth(t, k), nth(x_dot, k), **simulate_kwargs)
            for k in range(n_exp)
        ]
        rows = [dict(r, experiment=k) for k, rep in enumerate(reports) for r in rep.rows]
        return ValidationReport(
            rows=rows,
            simulation=reports[0].simulation,
            n_samples=sum(r.n_samples for r in reports),
            simulations=[r.simulation for r in reports],
        )
    X = as_2d(x, "x", names=model.state_names_)
    if t is None:
        raise DataError("validate needs t (sample times or the sampling interval).")
    tt = (
        check_time(t, X.shape[0])
        if model.time == "continuous"
        else np.arange(X.shape[0], dtype=float)
    )
    U = None if u is None else as_2d(u, "u", allow_1d=True)
    measured, predicted = model.one_step(X, U, tt, x_dot)
    one = metrics.nrmse(measured, predicted)
    sim = model.simulate(X[0], tt, U, **simulate_kwargs)
    k = len(sim.t)
    rows = []
    for i, name in enumerate(model.state_names_):
        rows.append(
            {
                "state": name,
                "one_step_nrmse": float(one[i]),
                "free_run_nrmse": float(metrics.nrmse(X[:k, i], sim.x[:, i])[0]),
                "free_run_rmse": float(metrics.rmse(X[:k, i], sim.x[:, i])[0]),
                "free_run_fit_percent": float(metrics.fit_percent(X[:k, i], sim.x[:, i])[0]),
            }
        )
    return ValidationReport(rows=rows, simulation=sim, n_samples=X.shape[0])


@dataclass
class ValidationReport:
    """Per-state validation figures, with the free-run simulation they came from."""

    rows: list[dict[str, Any]]
    simulation: SimulationResult
    n_samples: int
    simulations: list[SimulationResult] | None = None

    def __str__(self) -> str:
        multi = any("experiment" in r for r in self.rows)
        head = f"{'state':>8} {'one-step NRMSE':>15} {'free-run NRMSE':>15} {'fit %':>8}"
        lines = [("experiment " if multi else "") + head]
        for r in self.rows:
            lines.append(
                (f"{r['experiment']:>10} " if multi else "")
                + f"{r['state']:>8} {r['one_step_nrmse']:>15.4g} {r['free_run_nrmse']:>15.4g} "
                f"{r['free_run_fit_percent']:>8.2f}"
            )
        for sim in self.simulations or [self.simulation]:
            if not sim.success:
                lines.append(f"free run stopped early: {sim.message}")
        return "\n".join(lines)
