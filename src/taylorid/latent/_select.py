"""Which refined candidate a `TaylorIOModel` fit returns: the best on held-out data.

Every candidate (the linear model, the Taylor basis asked for) is refined by the
same simulation-error stages on the same windows, then judged on the same
held-out windows as a user runs a model on a new record: the state from the
window's first samples (`window_state`, what ``predict(init_window=...)`` does),
then the free run (the lagged form reads its state from the measured lags). The
returned model is the one with the lowest held-out error, so it is never worse
there than the linear model refined the same way: Taylor terms must earn their
place on data they were not fitted to.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from ..dynamics._windows import simulate_windows
from ._init import window_state
from ._settings import FitPlan, Settings
from ._stages import minimise

__all__ = ["Choice", "refine_and_select", "sibling"]


@dataclasses.dataclass
class Choice:
    """The selection's result: the winner's name, structure and parameters, and the others."""

    name: str
    form: Any
    theta: np.ndarray
    refined: dict[str, tuple[Any, np.ndarray]]


def refine_and_select(
    s: Settings,
    candidates: dict[str, tuple],
    plan: FitPlan,
    diag: dict[str, Any],
    linear: Any = None,
) -> Choice:
    """Refine each candidate by simulation error; return the lowest held-out error.

    A candidate is ``(structure, start)`` or ``(structure, start, (alpha, weights))``
    for a Tikhonov-regularised refinement (`minimise`).

    ``diag`` gets, per candidate, its stages, stress test, held-out MSE and size
    (``diag["candidates"]``), and ``diag["selection"]``: the winner and why. The
    winner's own entries (stages, stress test, held-out MSE, effective parameters)
    are also at the top level of ``diag``, where a single fit puts them.
    """
    table: dict[str, dict[str, Any]] = {}
    refined: dict[str, tuple[Any, np.ndarray]] = {}
    for name, (form, theta0, *ridge) in candidates.items():
        own: dict[str, Any] = {}
        t0 = time.perf_counter()
        theta = minimise(s, form, theta0, plan, own, ridge[0] if ridge else None)
        refined[name] = (form, theta)
        own["n_parameters"] = int(form.n_params)
        if linear is not None:  # as a user runs it: the state from each block's first samples
            own["held_out_mse"] = init_window_mse(form, theta, linear, plan)
        own["seconds"] = time.perf_counter() - t0
        table[name] = own
    errors = {k: v["held_out_mse"] for k, v in table.items()}
    bounded = {k for k, v in table.items() if (v["stress_test"] or {}).get("passed", True)}
    pool = {k: e for k, e in errors.items() if np.isfinite(e) and k in bounded}
    if not pool:  # nothing passed the stress test: the lowest error, with robust's warning
        pool = {k: e for k, e in errors.items() if np.isfinite(e)} or {list(candidates)[-1]: 0}
    chosen = min(pool, key=lambda k: pool[k])
    diag["candidates"] = table
    diag["selection"] = {
        "held_out_mse": errors,
        "bounded": sorted(bounded),
        "chosen": chosen,
        "reason": _reason(chosen, errors, bounded),
    }
    diag.update(table[chosen])
    form, theta = refined[chosen]
    return Choice(chosen, form, theta, refined)


def init_window_mse(form: Any, theta: np.ndarray, linear: Any, plan: FitPlan) -> float:
    """Held-out MSE with each window's state estimated from its burn-in, as `predict` does."""
    held = plan.held
    b = max(held.burn, form.n)
    errs = []
    for U, Y in zip(held.u, held.y, strict=True):
        x0 = window_state(form, theta, linear, U, Y, b)
        ys = simulate_windows(form, theta, x0[None], U[None], bound=plan.bound)[0][0]
        errs.append(np.mean((ys[b:] - Y[b:]) ** 2))
    e = float(np.mean(errs))
    return e if np.isfinite(e) else np.inf


def _reason(chosen: str, errors: dict[str, float], bounded: set[str]) -> str:
    """One sentence: why the winner won, with the margin over the runner-up."""
    if len(errors) == 1:
        return "the only candidate"
    out = sorted(k for k in errors if k not in bounded)
    note = f"; {', '.join(map(repr, out))} failed the stress test" if out else ""
    others = {k: v for k, v in errors.items() if k != chosen and k in bounded}
    if not others:
        return f"the only candidate that stays bounded under the stress test{note}"
    second = min(others, key=lambda k: others[k])
    e, e2 = errors[chosen], errors[second]
    return (
        f"lowest held-out simulation MSE among bounded candidates: {e:.4g}, against "
        f"{e2:.4g} for {second!r} ({e2 / e:.3g} times the winner's){note}"
    )


def sibling(model: Any, name: str, form: Any, theta: np.ndarray, degrees: tuple[int, ...]) -> Any:
    """Another refined candidate of ``model``'s fit as a fitted model (same data and scaling).

    The fitted model itself for its own candidate; otherwise a new estimator of the
    same parameters holding the candidate, with the fit's scaling, names and linear
    model, and the candidate's own diagnostics.
    """
    if name == model.diagnostics_["selection"]["chosen"]:
        return model
    other = type(model)(**model.get_params())
    for key in ("dt_", "input_names_", "output_names_", "n_inputs_", "n_outputs_"):
        setattr(other, key, getattr(model, key))
    for key in ("u_mean_", "u_std_", "y_mean_", "y_std_", "linear_"):
        if hasattr(model, key):
            setattr(other, key, getattr(model, key))
    other.degrees_ = degrees
    diag = {k: v for k, v in model.diagnostics_.items() if k not in ("candidates", "selection")}
    diag.update(model.diagnostics_["candidates"][name])
    other._set_fitted(form, theta, diag, model.diagnostics_["fit_seconds"])
    return other
