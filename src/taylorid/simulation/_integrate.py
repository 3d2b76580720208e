"""Free-run simulation of state-space models, guarded against blow-up.

Polynomial models fitted to data are often unstable outside the region the
data covered. Every simulation here is bounded: a bound on ``|x|`` and on the
number of right-hand-side evaluations stop it with ``success=False``, a
`SimulationWarning` and the part simulated so far, instead of hanging.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from ..exceptions import DataError, SimulationWarning
from ..utils._validation import as_2d, check_time
from ._record import SimulationResult

HOLDS = ("zoh", "linear", "cubic")

__all__ = [
    "HOLDS",
    "SimulationResult",
    "clip_states",
    "input_function",
    "rk4_sensitivity_step",
    "rk4_step",
    "simulate_batch",
    "simulate_discrete",
    "simulate_model",
    "simulate_ode",
    "substep_inputs",
]


def input_function(
    t: np.ndarray, u: np.ndarray | None, hold: str = "cubic"
) -> Callable[[float], np.ndarray]:
    """A function ``u(tau)`` from input samples ``u`` (K, m) at times ``t``.

    ``hold`` is ``"zoh"`` (constant between samples, as a DAC holds it),
    ``"linear"`` (straight lines between samples) or ``"cubic"`` (a C^2 cubic
    spline through the samples). The spline is the default for continuous
    simulation: stiff integrators take far fewer steps on a smooth input
    than on the kinks of linear interpolation (about 20x fewer on the robot).
    """
    if u is None:
        empty = np.zeros(0)
        return lambda tau: empty
    if hold not in HOLDS:
        raise ValueError(f"input hold must be one of {HOLDS}, got {hold!r}.")
    n = len(t)
    if hold == "cubic" and n >= 4:
        from scipy.interpolate import CubicSpline

        spline = CubicSpline(t, u, axis=0, bc_type="not-a-knot", extrapolate=True)
        return lambda tau: spline(min(max(tau, t[0]), t[-1]))
    if hold == "zoh":

        def u_of(tau: float) -> np.ndarray:
            k = int(np.searchsorted(t, tau, side="right")) - 1
            return u[min(max(k, 0), n - 1)]

        return u_of
    slope = np.diff(u, axis=0) / np.diff(t)[:, None]

    def u_lin(tau: float) -> np.ndarray:
        k = int(np.searchsorted(t, tau, side="right")) - 1
        k = min(max(k, 0), n - 2)
        return u[k] + slope[k] * (min(max(tau, t[0]), t[-1]) - t[k])

    return u_lin


class _NonFinite(Exception):
    """The right-hand side returned NaN or infinity (at the time in ``args[0]``)."""


class _Budget(Exception):
    pass


def simulate_ode(
    rhs: Callable[[np.ndarray, np.ndarray], np.ndarray],
    x0: np.ndarray,
    t: np.ndarray,
    u: np.ndarray | Callable[[float], Any] | None = None,
    *,
    hold: str = "cubic",
    method: str = "LSODA",
    rtol: float = 1e-6,
    atol: float = 1e-9,
    bound: np.ndarray | float | None = None,
    max_nfev: int | None = None,
    jac: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    substeps: int = 1,
) -> SimulationResult:
    """Integrate ``x' = rhs(x, u)`` and sample it at ``t``.

    Parameters
    ----------
    rhs : callable
        ``rhs(x, u)`` for one state vector ``x`` (n,) and input ``u`` (m,).
    x0 : array (n,)
        Initial state at ``t[0]``.
    t : array (K,)
        Strictly increasing sample times.
    u : array (K, m), callable or None
        Input samples (held or interpolated, see ``hold``) or ``u(tau)``.
    hold : {"cubic", "linear", "zoh"}
        How the input runs between samples, see `input_function`. With
        ``"zoh"`` the span is integrated piece by piece between input changes,
        which is exact for held inputs but slow for inputs that change at
        every sample.
    method : str
        A `scipy.integrate.solve_ivp` method (``"LSODA"`` by default: it
        switches to a stiff method when needed), or ``"rk4"``: fixed-step
        classical Runge-Kutta with ``substeps`` steps per sample interval.
    rtol, atol : float
        Tolerances for ``solve_ivp``.
    bound : float or array (n,), optional
        Stop when any ``|x_i|`` exceeds ``bound_i``.
    max_nfev : int, optional
        Stop after this many evaluations of ``rhs`` (default ``2000 * K``).
    jac : callable, optional
        ``jac(x, u)`` -> (n, n), passed to the implicit methods.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 11)
    >>> res = simulate_ode(lambda x, u: -x, np.array([1.0]), t)
    >>> res.success, bool(abs(res.x[-1, 0] - np.exp(-1.0)) < 1e-6)
    (True, True)
    """
    t = np.asarray(t, dtype=np.float64)
    x0 = np.asarray(x0, dtype=np.float64).reshape(-1)
    K = t.shape[0]
    if K < 2:
        raise DataError("simulation needs at least two time points.")
    if callable(u):
        u_of = u
        u_samples = np.array([np.atleast_1d(u(tk)) for tk in t]) if K else None
        segments = [(0, K - 1)]
    else:
        u_samples = None if u is None else np.asarray(u, dtype=np.float64).reshape(K, -1)
        u_of = input_function(t, u_samples, hold)
        segments = _segments(u_samples, hold, K)
    if bound is None:
        bound_arr = np.full(x0.shape, np.inf)
    else:
        bound_arr = np.broadcast_to(np.asarray(bound, dtype=np.float64), x0.shape)
    max_nfev = 2000 * K if max_nfev is None else int(max_nfev)
    nfev = 0

    def fun(tau: float, x: np.ndarray) -> np.ndarray:
        nonlocal nfev
        nfev += 1
        if nfev > max_nfev:
            raise _Budget
        with np.errstate(over="ignore", invalid="ignore"):
            dx = rhs(x, u_of(tau))
        if not np.all(np.isfinite(dx)):  # the integrator would shrink its step for ever
            raise _NonFinite(tau)
        return dx

    xs = np.full((K, x0.shape[0]), np.nan)
    xs[0] = x0
    reached = 0
    success, message = True, "The simulation reached the end of the time span."
    if np.any(np.abs(x0) > bound_arr):
        success, message = False, "The initial state is outside the bound."
    elif method == "rk4":
        reached, success, message, nfev = _rk4(rhs, u_of, t, xs, bound_arr, substeps, max_nfev)
    else:

        def escape(tau: float, x: np.ndarray) -> float:
            return float(np.min(bound_arr - np.abs(x)))

        escape.terminal = True  # type: ignore[attr-defined]
        jac_fun = None
        if jac is not None and method in ("LSODA", "BDF", "Radau"):
            jac_fun = lambda tau, x: jac(x, u_of(tau))  # noqa: E731
        for a, b in segments:
            kwargs: dict[str, Any] = {"jac": jac_fun} if jac_fun is not None else {}
            try:
                sol = solve_ivp(
                    fun,
                    (t[a], t[b]),
                    xs[a],
                    method=method,
                    t_eval=t[a : b + 1],
                    rtol=rtol,
                    atol=atol,
                    events=escape,
                    **kwargs,
                )
            except _Budget:
                success = False
                message = (
                    f"Stopped after {max_nfev} right-hand-side evaluations near t = {t[a]:.6g}."
                )
                break
            except _NonFinite as stop:
                success = False
                message = f"The right-hand side is not finite at t = {stop.args[0]:.6g}."
                break
            got = sol.y.shape[1]
            xs[a : a + got] = sol.y.T
            reached = a + got - 1
            if sol.status == 1 or not np.all(np.isfinite(sol.y)):
                t_stop = sol.t_events[0][0] if sol.t_events and len(sol.t_events[0]) else t[reached]
                success = False
                message = (
                    f"The state left the bound |x| <= {bound_arr.tolist()} at t = {t_stop:.6g}."
                )
                break
            if sol.status < 0:
                success, message = False, f"The integrator failed: {sol.message}"
                break
    n_ok = K if success else reached + 1
    res = SimulationResult(
        t=t[:n_ok],
        x=xs[:n_ok],
        u=None if u_samples is None else u_samples[:n_ok],
        success=success,
        message=message,
        nfev=nfev,
    )
    if not success:
        warnings.warn(message, SimulationWarning, stacklevel=3)
    return res


def _segments(u: np.ndarray | None, hold: str, K: int) -> list[tuple[int, int]]:
    """Integration segments: the whole span, or runs of a held constant input."""
    if u is None or hold != "zoh":
        return [(0, K - 1)]
    change = np.flatnonzero(np.any(np.diff(u, axis=0) != 0, axis=1)) + 1
    bounds = [0, *change.tolist(), K - 1]
    segs = []
    for a, b in itertools.pairwise(bounds):
        if b > a:
            segs.append((a, b))
    return segs or [(0, K - 1)]


def rk4_step(
    f: Callable[[np.ndarray, np.ndarray], np.ndarray],
    x: np.ndarray,
    h: float,
    u_start: np.ndarray,
    u_mid: np.ndarray,
    u_end: np.ndarray,
) -> np.ndarray:
    """One classical Runge-Kutta step of ``x' = f(x, u)`` with the input at 0, h/2 and h.

    ``x`` may be one state (n,) or a batch (B, n). The RK4 of plain simulation
    (`simulate_ode` with ``method="rk4"`` and `simulate_batch` take it);
    `rk4_sensitivity_step` is the same step carrying forward sensitivities.

    Examples
    --------
    >>> x = rk4_step(lambda x, u: -x, np.array([1.0]), 0.1, None, None, None)
    >>> bool(abs(x[0] - np.exp(-0.1)) < 1e-7)
    True
    """
    k1 = f(x, u_start)
    k2 = f(x + 0.5 * h * k1, u_mid)
    k3 = f(x + 0.5 * h * k2, u_mid)
    k4 = f(x + h * k3, u_end)
    return x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_sensitivity_step(
    rate: Callable[[np.ndarray, np.ndarray, np.ndarray | None], tuple[np.ndarray, Any]],
    x: np.ndarray,
    S: np.ndarray | None,
    h: float,
    u_start: np.ndarray,
    u_mid: np.ndarray,
    u_end: np.ndarray,
) -> tuple[np.ndarray, np.ndarray | None]:
    """One RK4 step of ``x' = f(x, u)`` and, given ``S``, of its sensitivity ``S' = f_x S + f_p``.

    ``rate(x, u, S)`` returns ``f`` and ``f_x S + f_p`` (``None`` when ``S`` is).
    Differentiating the step itself makes the sensitivity the exact derivative of
    the discrete RK4 solution, which is what a simulation-error fit needs.

    Examples
    --------
    >>> def rate(x, u, S):  # x' = -p x at p = 1: dx/dp = -t exp(-t)
    ...     return -x, (None if S is None else -S - x[:, :, None])
    >>> x, S = np.ones((1, 1)), np.zeros((1, 1, 1))
    >>> for _ in range(10):
    ...     x, S = rk4_sensitivity_step(rate, x, S, 0.1, None, None, None)
    >>> bool(abs(S[0, 0, 0] + np.exp(-1.0)) < 1e-5)
    True
    """
    k1, d1 = rate(x, u_start, S)
    k2, d2 = rate(x + 0.5 * h * k1, u_mid, None if S is None else S + 0.5 * h * d1)
    k3, d3 = rate(x + 0.5 * h * k2, u_mid, None if S is None else S + 0.5 * h * d2)
    k4, d4 = rate(x + h * k3, u_end, None if S is None else S + h * d3)
    x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    if S is not None:
        S = S + (h / 6.0) * (d1 + 2 * d2 + 2 * d3 + d4)
    return x, S


def substep_inputs(
    uk: np.ndarray, uk1: np.ndarray, s: int, substeps: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The input at the start, middle and end of RK4 substep ``s`` of a sample interval.

    Linear between the samples ``uk`` and ``uk1``: what `simulate_batch` and
    `refine_simulation_error` integrate with.
    """
    a = s / substeps
    ua = (1 - a) * uk + a * uk1
    um = (1 - a - 0.5 / substeps) * uk + (a + 0.5 / substeps) * uk1
    ue = (1 - a - 1.0 / substeps) * uk + (a + 1.0 / substeps) * uk1
    return ua, um, ue


def clip_states(
    x: np.ndarray, S: np.ndarray | None, lim: np.ndarray
) -> tuple[np.ndarray, np.ndarray | None]:
    """States clipped at ``lim`` (non-finite ones set to it), their sensitivities zeroed there.

    A clipped state no longer depends on the parameters, so a diverging trial
    gives large, finite residuals and a Jacobian without NaN.
    """
    bad = ~np.isfinite(x)
    over = np.abs(x) > lim
    if not (bad.any() or over.any()):
        return x, S
    x = np.clip(np.where(bad, lim, x), -lim, lim)
    if S is not None:
        S[bad | over] = 0.0
        if not np.all(np.isfinite(S)):
            S = np.nan_to_num(S, nan=0.0, posinf=0.0, neginf=0.0)
    return x, S


def simulate_batch(
    f: Callable[[np.ndarray, np.ndarray], np.ndarray],
    x0: np.ndarray,
    u: np.ndarray,
    dt: float,
    *,
    discrete: bool = False,
    substeps: int = 1,
    bound: np.ndarray | None = None,
) -> np.ndarray:
    """Simulate ``B`` systems at once on a uniform grid: ``x0`` (B, n) -> states (K, B, n).

    ``f(x, u)`` maps a batch (B, n) and one input sample (m,) to (B, n):
    derivatives (RK4, ``substeps`` per sample, input linear between samples)
    or, if ``discrete``, next states. ``u`` is (K, m), possibly (K, 0). A state
    that is not finite or leaves ``bound`` is clipped there, so a diverging
    member of the batch gives large, finite values and the others go on.
    """
    K = u.shape[0]
    B, n = x0.shape
    x = np.array(x0, dtype=float)
    out = np.empty((K, B, n))
    out[0] = x
    lim = np.full(n, np.inf) if bound is None else np.asarray(bound, dtype=float)
    h = dt / substeps
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(K - 1):
            uk, uk1 = u[k], u[k + 1]
            if discrete:
                x = f(x, uk)
            else:
                for s in range(substeps):
                    x = rk4_step(f, x, h, *substep_inputs(uk, uk1, s, substeps))
            x = np.clip(np.where(np.isfinite(x), x, lim), -lim, lim)
            out[k + 1] = x
    return out


def _rk4(
    rhs: Callable[[np.ndarray, np.ndarray], np.ndarray],
    u_of: Callable[[float], np.ndarray],
    t: np.ndarray,
    xs: np.ndarray,
    bound: np.ndarray,
    substeps: int,
    max_nfev: int,
) -> tuple[int, bool, str, int]:
    nfev = 0
    x = xs[0].copy()
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(len(t) - 1):
            h = (t[k + 1] - t[k]) / substeps
            for s in range(substeps):
                tau = t[k] + s * h
                # The input at the stage times, as ``hold`` interpolates it.
                uk = u_of(tau)
                um = u_of(tau + 0.5 * h)
                ue = u_of(tau + h) if s < substeps - 1 else um
                x = rk4_step(rhs, x, h, uk, um, ue)
                nfev += 4
            if not np.all(np.isfinite(x)) or np.any(np.abs(x) > bound):
                return k, False, f"The state left the bound at t = {t[k + 1]:.6g}.", nfev
            xs[k + 1] = x
            if nfev > max_nfev:
                return k + 1, False, f"Stopped after {max_nfev} right-hand-side evaluations.", nfev
    return len(t) - 1, True, "The simulation reached the end of the time span.", nfev


def simulate_discrete(
    step: Callable[[np.ndarray, np.ndarray], np.ndarray],
    x0: np.ndarray,
    n_steps: int,
    u: np.ndarray | None = None,
    *,
    bound: np.ndarray | float | None = None,
    t: np.ndarray | None = None,
) -> SimulationResult:
    """Iterate ``x[k+1] = step(x[k], u[k])`` for ``n_steps`` samples, with the same guard."""
    x0 = np.asarray(x0, dtype=np.float64).reshape(-1)
    xs = np.full((n_steps, x0.shape[0]), np.nan)
    xs[0] = x0
    bound_arr = np.full(x0.shape, np.inf) if bound is None else np.broadcast_to(bound, x0.shape)
    empty = np.zeros(0)
    success, message, k_end = True, "The simulation reached the end of the time span.", n_steps
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(n_steps - 1):
            nxt = step(xs[k], empty if u is None else u[k])
            if not np.all(np.isfinite(nxt)) or np.any(np.abs(nxt) > bound_arr):
                success, k_end = False, k + 1
                limit = np.asarray(bound_arr).tolist()
                message = f"The state left the bound |x| <= {limit} at step {k + 1}."
                break
            xs[k + 1] = nxt
    tt = np.arange(n_steps, dtype=float) if t is None else np.asarray(t, dtype=float)
    if not success:
        warnings.warn(message, SimulationWarning, stacklevel=3)
    return SimulationResult(
        t=tt[:k_end],
        x=xs[:k_end],
        u=None if u is None else u[:k_end],
        success=success,
        message=message,
        nfev=k_end - 1,
    )


def simulate_model(
    rhs: Callable[[np.ndarray], np.ndarray],
    jac: Callable[[np.ndarray], np.ndarray] | None,
    x0: Any,
    t: Any,
    u: Any = None,
    *,
    discrete: bool = False,
    state_scale: np.ndarray | None = None,
    hold: str = "cubic",
    method: str = "LSODA",
    rtol: float = 1e-6,
    atol: Any = None,
    bound: Any = None,
    max_nfev: int | None = None,
    substeps: int = 1,
) -> SimulationResult:
    """Free run of a fitted model given as ``rhs(z)`` and ``jac(z)`` over ``z = [x, u]``.

    ``discrete`` iterates ``x[k+1] = rhs(z)``; otherwise `simulate_ode`
    integrates ``x' = rhs(z)``. ``state_scale`` (the largest ``|x_i|`` seen in
    training) sets the default ``bound`` (10 times it) and ``atol`` (1e-9 times it).
    """
    x0 = np.asarray(x0, dtype=np.float64).reshape(-1)
    n = x0.shape[0]
    scale = np.ones(n) if state_scale is None else np.asarray(state_scale, dtype=float)
    if scale.shape != (n,):
        raise DataError(f"Expected {scale.shape[0]} initial states in x0, got {n}.")
    scale = np.where(scale > 0, scale, 1.0)
    t_arr = np.asarray(t, dtype=np.float64)
    K = int(t_arr.shape[0]) if t_arr.ndim else int(t_arr)
    bound = 10.0 * scale if bound is None else bound
    u_arr = None
    if u is not None and not callable(u):
        u_arr = as_2d(u, "u", allow_1d=True)
        if u_arr.shape[0] != K:
            raise DataError(
                "Found input variables with inconsistent numbers of samples: "
                f"[t: {K}, u: {u_arr.shape[0]}]."
            )

    def f(xk: np.ndarray, uk: np.ndarray) -> np.ndarray:
        return rhs(np.concatenate([xk, uk]))

    if discrete:
        return simulate_discrete(f, x0, K, u_arr, bound=bound, t=t_arr if t_arr.ndim else None)
    return simulate_ode(
        f,
        x0,
        check_time(t_arr, K),
        u if callable(u) else u_arr,
        hold=hold,
        method=method,
        rtol=rtol,
        atol=1e-9 * scale if atol is None else atol,
        bound=bound,
        max_nfev=max_nfev,
        jac=None if jac is None else (lambda xk, uk: jac(np.concatenate([xk, uk]))),
        substeps=substeps,
    )
