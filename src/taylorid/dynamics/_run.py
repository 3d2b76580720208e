"""How a `TaylorSystem` runs: its free run, its guarded measured-state run, its rest state.

Free functions over the system, as python-control's ``input_output_response`` and
``find_eqpt`` are: the system's methods call them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..exceptions import DataError
from ..simulation._integrate import simulate_model
from ..simulation._record import Simulation
from ..simulation._windows import simulate_windows

__all__ = [
    "EQUILIBRIUM_ITERATIONS",
    "free_run",
    "operating_point",
    "rest_state",
    "simulate_measured",
]

#: Newton iterations for an equilibrium; the map is a polynomial, so a root nearby
#: converges quadratically in a handful, and 50 leaves room for a far start.
EQUILIBRIUM_ITERATIONS = 50


def operating_point(value: Any, names: Sequence[str], what: str) -> np.ndarray:
    """``value`` as one real, finite number per name: an operating point, checked at the
    system's door (`TaylorSystem.linearize`, `rest_state`), the names in the messages."""
    count, noun = len(names), ("input" if what == "u0" else "state")
    if _has_complex(value):
        raise DataError(f"{what} must be real numbers; got {value!r:.80}.")
    try:
        a = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise DataError(f"{what} must be {count} {noun} value(s); got {value!r:.80}.") from None
    if a.shape != (count,):
        where = "for the operating point" if what == "u0" else "in x0"
        raise DataError(f"Expected {count} {noun} value(s) {where}, got {a.size}.")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        i = int(bad[0])
        raise DataError(f"{what}: {noun} {names[i]!r} is {a[i]}; an operating point is finite.")
    return a


def _has_complex(value: Any) -> bool:
    items = value if isinstance(value, list | tuple) else [value]
    return any(isinstance(v, complex) for v in items) or np.iscomplexobj(np.asarray(value))


def rest_state(system: Any, u0: Any = None) -> np.ndarray:
    """`TaylorSystem.rest_state`: Newton on ``f(x, u0) = x`` (or ``= 0``), backtracking."""

    m = system.n_inputs
    u = np.zeros(m) if u0 is None else operating_point(u0, system.input_names, "u0")
    us = system.scale_u(u)[None]
    n = system.n_states
    x = np.zeros((1, n))
    eye = np.eye(n) if system.time == "discrete" else np.zeros((n, n))

    def residual(x: np.ndarray) -> np.ndarray:
        r = system.structure.rate(x, us, system.theta)[0]
        return r - x[0] if system.time == "discrete" else r

    r = residual(x)
    for _ in range(EQUILIBRIUM_ITERATIONS):
        if not np.all(np.isfinite(r)):
            break
        J = system.structure.jacobians(x, us, system.theta)[0][0] - eye
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        for _ in range(40):  # backtracking: the residual must fall
            r_new = residual(x + step[None])
            if np.all(np.isfinite(r_new)) and np.linalg.norm(r_new) < np.linalg.norm(r):
                break
            step = step / 2
        else:  # no step lowers it: a root here, or none this way
            break
        x, r = x + step[None], r_new
        if np.linalg.norm(step) <= 1e-12 * (1.0 + np.linalg.norm(x)):
            return x[0]
    if np.all(np.isfinite(r)) and np.linalg.norm(r) <= 1e-10 * (1.0 + np.linalg.norm(x)):
        return x[0]
    raise DataError(
        f"No equilibrium found for the input {u.tolist()}: Newton's method did not "
        f"converge from the origin. Give the operating point x0 yoursystem."
    )


def free_run(system: Any, U: np.ndarray, x0: Any) -> Simulation:
    """A latent system's free run on its sample grid from ``x0`` (default the origin)."""
    n = system.n_states
    state = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).reshape(-1)
    if state.shape != (n,):
        raise DataError(f"x0 must have {n} entries, got shape {state.shape}.")
    ys, _, X = simulate_windows(
        system.structure, system.theta, state[None], system.scale_u(U)[None], states=True
    )
    y = system.unscale_y(ys[0])
    ok = bool(np.all(np.isfinite(y)))
    big = float(np.abs(X[0]).max()) if X[0].size else 0.0
    ok = ok and big < 1e12
    msg = (
        "The simulation reached the end of the time span."
        if ok
        else "The simulation diverged (states non-finite or beyond 1e12)."
    )
    return Simulation(np.arange(len(U)) * (system.dt or 1.0), X[0], y, U, ok, msg)


def simulate_measured(system: Any, u: Any, x0: Any, t: Any, options: dict) -> Simulation:
    """A measured-state system's guarded run over the times ``t`` (`simulate_model`)."""
    if t is None:
        raise DataError("A measured-state system needs the times t to simulate over.")
    if x0 is None:
        raise DataError("A measured-state system needs its initial state x0.")
    if system.n_inputs and u is None:
        raise DataError(f"This system has {system.n_inputs} input(s); pass u.")
    structure, theta, n = system.structure, system.theta, system.n_states
    F, _ = structure.split(theta)
    lib = structure.lib_f
    active = np.flatnonzero(structure.free_f.any(axis=0))
    Fa = F[:, active]

    def rhs(z: np.ndarray) -> np.ndarray:
        return Fa @ lib.transform_points(z[None, :])[0][active]

    def jac(z: np.ndarray) -> np.ndarray:
        return Fa @ lib.jacobian(z[None, :])[0][active][:, :n]

    res = simulate_model(
        rhs,
        jac,
        x0,
        t,
        u,
        discrete=system.time == "discrete",
        state_scale=system.state_scale,
        **options,
    )
    if system.output_equation and len(res.t):
        res.y = system.g(0.0, res.x, res.u if system.n_inputs else None)
    return res
