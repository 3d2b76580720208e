"""The start of a fit that refines a given system (``fit(u, y, init_system=...)``).

MATLAB's ``pem(data, init_sys)`` and ``nlssest(data, init_sys)``: the structure (any
registered kind, a user's own included), its parameters as the start and its scaling
are the given system's; only the refinement by simulation error runs, on the windows
the state form uses. The windows start from the given system's linear model's
smoothed states where it has one of the right order, else from its own free run from
the state its initial-state estimator gives; each round re-estimates them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..dynamics._system import TaylorSystem
from ..exceptions import DataError
from ..simulation._linear import kalman_smoother
from ..simulation._windows import simulate_windows
from ._plan import protocol_window, windows
from ._settings import Settings

__all__ = ["check_given", "init_given"]


def check_given(system: Any, m: int, p: int) -> TaylorSystem:
    """``system`` if it is a `TaylorSystem` of latent states with ``m`` inputs, ``p`` outputs."""
    if not isinstance(system, TaylorSystem):
        raise DataError(f"init_system must be a TaylorSystem, got {type(system).__name__}.")
    if (system.n_inputs, system.n_outputs) != (m, p):
        raise DataError(
            f"init_system has {system.n_inputs} input(s) and {system.n_outputs} output(s); "
            f"the data have {m} and {p}."
        )
    if system.kind != "latent":
        raise DataError("init_system has measured states: refine it with TaylorModel.")
    if system.structure.run_start(1):
        raise DataError(
            f"init_system's {system.structure.kind} structure holds its state in the lags of "
            "the record; fit the lagged form with structure='lagged' instead."
        )
    return system


def init_given(
    s: Settings, system: TaylorSystem, scaled: list, est: list, held: list, diag: dict
) -> tuple[dict[str, tuple], Any]:
    """The one candidate (the given system's structure and parameters) and its fit plan."""
    form, theta, lin = system.structure, system.theta, system.linear
    smooth = lin is not None and lin.n_states == form.linear_states()
    states = []
    for rec in scaled:
        U, Y = rec.u, rec.y
        if smooth:
            X = kalman_smoother(lin, U, Y)
            X = np.hstack([X, np.zeros((len(X), form.n - X.shape[1]))])
        else:
            w = max(min(protocol_window(len(Y)), len(Y)), form.min_init_window())
            x0 = system.initial_state_estimator.estimate(form, theta, U, Y, w)
            X = simulate_windows(form, theta, x0[None], U[None], states=True)[2][0]
        if not np.all(np.isfinite(X)):
            raise DataError("init_system diverges on the estimation data: it cannot start a fit.")
        states.append(X)
    if max(float(np.abs(X).max()) for X in states) == 0:
        raise DataError("init_system's states do not move on the estimation data.")
    radius = None
    if not smooth:  # the settling time of the given system's linearisation at the origin
        eig = np.linalg.eigvals(system.linearize(x0=np.zeros(form.n)).A)
        if system.time == "continuous":
            eig = np.exp(eig * (system.dt or 1.0))
        radius = float(np.abs(eig).max())
    plan = windows(s, lin, est, held, states, scaled, radius=radius)
    diag["initialisation"] = {"chosen": f"the given {form.kind} system"}
    return {"given": (form, theta)}, plan
