"""Simulation-error minimisation with exact gradients, on batches of windows.

`simulate_windows` runs ``B`` windows of a form (`taylorid.forms`) at once,
each from its own initial state, and propagates the forward sensitivities
``S = dx/dtheta`` with the form's exact one-step Jacobians:
``S[k+1] = f_x S[k] + f_theta`` and ``dy[k] = g_x S[k] + g_theta``. One pass
gives the residuals and the whole Jacobian; the cost of a Jacobian is one
simulation, not one per parameter as with finite differences.

Truncated windows (multiple shooting with fixed initial states, the first
``burn`` samples of each left out of the cost) keep the optimiser out of the
unstable regions a whole-record simulation can fall into and cost ``window``
sequential steps instead of ``K``. States are clipped at ``bound``, so a
diverging trial gives large finite residuals and is rejected, never a crash.

`levenberg_marquardt` minimises the windows' squared error, stops early when
the held-out error has not improved for ``patience`` iterations, and returns
the parameters with the best held-out error.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "Trace",
    "Windows",
    "levenberg_marquardt",
    "make_windows",
    "refresh_initial_states",
    "simulate_windows",
    "window_mse",
    "window_residuals",
]


@dataclass
class Windows:
    """``B`` windows: initial states (B, n), inputs (B, W, m), outputs (B, W, p), burn-in."""

    x0: np.ndarray
    u: np.ndarray
    y: np.ndarray
    burn: int

    @property
    def n_residuals(self) -> int:
        B, W, p = self.y.shape
        return B * (W - self.burn) * p


def make_windows(
    records: list[tuple[np.ndarray, np.ndarray, np.ndarray]], length: int, burn: int
) -> Windows:
    """Cut records ``(u, y, x0_sequence)`` into windows of ``length`` samples.

    Windows overlap by ``burn`` samples, so every sample after a record's
    first ``burn`` is scored; when the record does not end on a window, one
    more window ends at its last sample (overlapping the one before it).
    Records shorter than ``length`` are skipped.
    """
    length = int(length)
    burn = int(min(burn, length - 1))
    step = length - burn
    x0s, us, ys = [], [], []
    for u, y, xs in records:
        K = len(y)
        if K < length:
            continue
        starts = list(range(0, K - length + 1, step))
        if starts[-1] + length < K:
            starts.append(K - length)
        for s in starts:
            x0s.append(xs[s])
            us.append(u[s : s + length])
            ys.append(y[s : s + length])
    if not x0s:
        raise ValueError(f"no record has {length} samples for a window.")
    return Windows(np.array(x0s), np.array(us), np.array(ys), burn)


def simulate_windows(
    form: Any,
    theta: np.ndarray,
    x0: np.ndarray,
    u: np.ndarray,
    *,
    sensitivities: bool = False,
    wrt_x0: bool = False,
    bound: np.ndarray | float = np.inf,
    states: bool = False,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Outputs (B, W, p), their Jacobian (B, W, p, P) or None, and the states.

    The states are the final ones (B, n), or with ``states`` the whole
    trajectory (B, W, n). ``wrt_x0`` appends the ``n`` initial states to the
    parameters of the Jacobian (for estimating an initial state from an init
    window); without ``sensitivities`` the Jacobian is then only theirs.
    """
    B, W, _ = u.shape
    n, p = form.n, form.p
    sa, oa = form.split(theta)
    jac = sensitivities or wrt_x0
    P = form.n_params + (n if wrt_x0 else 0)
    x = np.array(x0, dtype=float)
    S = None
    if jac:
        S = np.zeros((B, n, P))
        if wrt_x0:
            S[:, :, P - n :] = np.eye(n)
    y = np.empty((B, W, p))
    dy = np.empty((B, W, p, P)) if jac else None
    X = np.empty((B, W, n)) if states else None
    lim = np.broadcast_to(np.asarray(bound, dtype=float), (n,))
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(W):
            if X is not None:
                X[:, k] = x
            y[:, k], dyk, x, S = form.evaluate(x, S, u[:, k], sa, oa)
            if jac:
                dy[:, k] = dyk
            bad = ~np.isfinite(x)
            over = np.abs(x) > lim
            if over.any() or bad.any():
                x = np.clip(np.where(bad, lim, x), -lim, lim)
                if S is not None:
                    S[over | bad] = 0.0  # the clipped state no longer depends on theta
                    if not np.all(np.isfinite(S)):
                        S = np.nan_to_num(S, nan=0.0, posinf=0.0, neginf=0.0)
    if jac and not sensitivities:
        dy = dy[..., form.n_params :]
    return y, dy, (X if states else x)


def window_residuals(
    form: Any, theta: np.ndarray, win: Windows, bound: Any, jac: bool
) -> tuple[np.ndarray, np.ndarray | None]:
    """Residuals (and Jacobian) of the windows after their burn-in, flattened."""
    y, dy, _ = simulate_windows(form, theta, win.x0, win.u, sensitivities=jac, bound=bound)
    b = win.burn
    r = (y[:, b:] - win.y[:, b:]).reshape(-1)
    J = dy[:, b:].reshape(len(r), -1) if jac else None
    return r, J


def window_mse(form: Any, theta: np.ndarray, win: Windows, bound: Any) -> float:
    """Mean squared error of the windows after their burn-in."""
    r = window_residuals(form, theta, win, bound, False)[0]
    return float(r @ r) / len(r)


def refresh_initial_states(
    form: Any, theta: np.ndarray, win: Windows, bound: Any, iterations: int = 3
) -> Windows:
    """Each window's initial state re-estimated from its own first ``burn`` samples.

    Batched Gauss-Newton on ``x0`` (one small system per window), a step kept
    only where it lowers that window's error: the model's own estimate of where
    each window starts, as a test record's state comes from its init window.
    The samples after the burn-in, which the cost scores, are not used.
    """
    b = win.burn
    if b == 0:
        return win
    x0 = win.x0.copy()
    n = x0.shape[1]

    def errors(x: np.ndarray, jac: bool):
        y, dx, _ = simulate_windows(form, theta, x, win.u[:, :b], wrt_x0=jac, bound=bound)
        return y - win.y[:, :b], dx

    r, dx = errors(x0, True)
    cost = np.einsum("bkp,bkp->b", r, r)
    for _ in range(iterations):
        J = dx.reshape(len(x0), -1, n)
        H = np.einsum("bri,brj->bij", J, J)
        g = np.einsum("bri,br->bi", J, r.reshape(len(x0), -1))
        damp = 1e-9 * np.trace(H, axis1=1, axis2=2)[:, None, None] + 1e-300
        try:
            step = np.linalg.solve(H + damp * np.eye(n), -g[:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            break
        trial = x0 + step
        r_new, dx_new = errors(trial, True)
        c_new = np.einsum("bkp,bkp->b", r_new, r_new)
        better = np.isfinite(c_new) & (c_new < cost)
        if not better.any():
            break
        x0[better], cost[better] = trial[better], c_new[better]
        r[better], dx[better] = r_new[better], dx_new[better]
    return Windows(x0, win.u, win.y, win.burn)


@dataclass
class Trace:
    """What the optimiser did: costs per iteration, held-out costs, timings."""

    cost: list[float] = field(default_factory=list)
    held_out: list[float] = field(default_factory=list)
    seconds_per_iteration: list[float] = field(default_factory=list)
    best_iteration: int = 0
    stopped: str = ""

    def as_dict(self) -> dict[str, Any]:
        return {
            "iterations": len(self.cost) - 1,
            "cost_first": self.cost[0] if self.cost else None,
            "cost_last": self.cost[-1] if self.cost else None,
            "held_out_best": min(self.held_out) if self.held_out else None,
            "best_iteration": self.best_iteration,
            "seconds_per_iteration": float(np.median(self.seconds_per_iteration))
            if self.seconds_per_iteration
            else None,
            "stopped": self.stopped,
        }


def levenberg_marquardt(
    fun: Callable[[np.ndarray, bool], tuple[np.ndarray, np.ndarray | None]],
    theta0: np.ndarray,
    *,
    held_out: Callable[[np.ndarray], float] | None = None,
    max_iter: int = 100,
    patience: int = 10,
    rtol: float = 1e-7,
) -> tuple[np.ndarray, Trace]:
    """Minimise ``|r(theta)|^2`` by Levenberg-Marquardt with column scaling.

    ``fun(theta, jac)`` returns the residuals and, with ``jac``, their
    Jacobian. Each iteration solves the damped normal equations through one
    eigendecomposition of the scaled Gauss-Newton matrix, so several damping
    values cost little; a trial that is not finite or not better is
    rejected and the damping raised. With ``held_out``, the returned
    parameters are those of the best held-out cost seen, and the loop stops
    after ``patience`` iterations without improving it.

    Examples
    --------
    >>> t = np.linspace(0, 1, 50); y = 2.0 * np.exp(-3.0 * t)
    >>> def fun(th, jac):
    ...     e = np.exp(-th[1] * t); r = th[0] * e - y
    ...     return r, (np.column_stack([e, -th[0] * t * e]) if jac else None)
    >>> th, tr = levenberg_marquardt(fun, np.array([1.0, 1.0]))
    >>> th.round(6)
    array([2., 3.])
    """
    theta = np.array(theta0, dtype=float)
    r, J = fun(theta, True)
    cost = float(r @ r) if np.all(np.isfinite(r)) else np.inf
    trace = Trace(cost=[cost])
    best = theta.copy()
    best_val = held_out(theta) if held_out is not None else cost
    trace.held_out.append(best_val)
    lam, stall, since_best = 1e-3, 0, 0
    for it in range(1, max_iter + 1):
        t0 = time.perf_counter()
        g = J.T @ r
        H = J.T @ J
        d = np.sqrt(np.maximum(np.diag(H), 1e-300))
        w, V = np.linalg.eigh(H / np.outer(d, d))
        gs = V.T @ (g / d)
        accepted = False
        for _ in range(12):
            step = -(V @ (gs / (np.maximum(w, 0.0) + lam))) / d
            trial = theta + step
            r_new, J_new = fun(trial, True)
            c_new = float(r_new @ r_new) if np.all(np.isfinite(r_new)) else np.inf
            if c_new < cost:
                accepted = True
                break
            lam *= 4.0
        if not accepted:
            trace.stopped = "no decrease at the largest damping"
            break
        lam = max(lam / 3.0, 1e-12)
        rel = (cost - c_new) / max(cost, 1e-300)
        theta, r, J, cost = trial, r_new, J_new, c_new
        trace.cost.append(cost)
        val = held_out(theta) if held_out is not None else cost
        trace.held_out.append(val)
        trace.seconds_per_iteration.append(time.perf_counter() - t0)
        if val < best_val:
            best, best_val, since_best = theta.copy(), val, 0
            trace.best_iteration = it
        else:
            since_best += 1
            if since_best >= patience:
                trace.stopped = f"held-out error not improved for {patience} iterations"
                break
        stall = stall + 1 if rel < rtol else 0
        if stall >= 3:
            trace.stopped = "converged (relative decrease below rtol)"
            break
    else:
        trace.stopped = "max_iter reached"
    return best, trace
