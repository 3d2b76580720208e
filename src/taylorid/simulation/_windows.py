"""Simulation windows with exact sensitivities: what simulation-error fits minimise.

`simulate_windows` runs ``B`` windows of a structure
(`taylorid.dynamics.StateSpaceStructure`, `taylorid.dynamics.LaggedStructure`) at once,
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

A state-space structure over monomials runs in the compiled kernel
(`taylorid.dynamics._kernels`, Numba) where it is installed; everything else,
and every structure without Numba, in the NumPy loop below.

`taylorid.solvers.levenberg_marquardt_sums` minimises the windows' squared error on
their Gauss-Newton sums (`taylorid.dynamics._sums.WindowSums`, chunk by chunk).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._integrate import clip_states
from ._kernels import active_kernel, kernel_applies, kernel_threads, run_windows

__all__ = [
    "STOP_FIRST",
    "Windows",
    "count_windows",
    "make_windows",
    "refresh_initial_states",
    "simulate_windows",
    "spread",
    "window_mse",
    "window_residuals",
]


#: A trial with a threshold (`window_residuals` with ``above``) runs this share of its
#: windows first, then batches that double what has run, checked after each. A rejected
#: trial of Bouc-Wen's fit is known to be one after a median 7 % of its windows; one that
#: is accepted pays a kernel call per batch.
STOP_FIRST = 16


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


def make_windows(records: list[Any], length: int, burn: int, most: int | None = None) -> Windows:
    """Cut records (`Record`: ``u``, ``y`` and the states ``x`` each window may start from)
    into windows of ``length`` samples.

    Windows overlap by ``burn`` samples, so every sample after a record's
    first ``burn`` is scored; when the record does not end on a window, one
    more window ends at its last sample (overlapping the one before it).
    Records shorter than ``length`` are skipped. ``most``: at most this many samples in
    all (and at least one window), the windows kept spread evenly over every record
    (`spread`), so that a subset still covers the operating points of the whole record.
    """
    length = int(length)
    burn = int(min(burn, length - 1))
    step = length - burn
    cuts = []  # (record, first sample) of every window
    for r, rec in enumerate(records):
        K = len(rec.y)
        if K < length:
            continue
        starts = list(range(0, K - length + 1, step))
        if starts[-1] + length < K:
            starts.append(K - length)
        cuts += [(r, s) for s in starts]
    if not cuts:
        raise ValueError(f"no record has {length} samples for a window.")
    cuts = [cuts[i] for i in spread(len(cuts), length, most)]
    x0s = [records[r].x[s] for r, s in cuts]
    us = [records[r].u[s : s + length] for r, s in cuts]
    ys = [records[r].y[s : s + length] for r, s in cuts]
    return Windows(np.array(x0s), np.array(us), np.array(ys), burn)


def spread(n_windows: int, length: int, most: int | None) -> np.ndarray:
    """Which of ``n_windows`` windows of ``length`` samples to keep within ``most`` samples:
    all of them, or as many as fit (at least one) at evenly spaced places from the first
    to the last."""
    if most is None or n_windows * length <= most:
        return np.arange(n_windows)
    keep = max(1, int(most) // length)
    return np.unique(np.round(np.linspace(0, n_windows - 1, keep)).astype(int))


def count_windows(lengths: list[int], length: int, burn: int, most: int | None = None) -> int:
    """How many windows `make_windows` cuts from records of ``lengths``, without cutting them."""
    length, burn = int(length), int(min(burn, length - 1))
    step = length - burn
    total = 0
    for K in lengths:
        if K >= length:
            starts = (K - length) // step + 1
            total += starts + (1 if (starts - 1) * step + length < K else 0)
    return len(spread(total, length, most)) if total else 0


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
    jac_from: int = 0,
    into: tuple[np.ndarray, np.ndarray | None] | None = None,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Outputs (B, W, p), their Jacobian (B, W - jac_from, p, P) or None, and the states.

    The states are the final ones (B, n), or with ``states`` the whole
    trajectory (B, W, n). ``wrt_x0`` appends the ``n`` initial states to the
    parameters of the Jacobian (for estimating an initial state from an init
    window); without ``sensitivities`` the Jacobian is then only theirs. The
    Jacobian's rows start at sample ``jac_from``: a window's burn-in is simulated with
    its sensitivities, which the later samples need, but not scored, so its output
    rows are neither kept nor copied out (`window_residuals`). ``into = (y, dy)`` gives
    C-contiguous arrays of those shapes to write the outputs and the Jacobian to (``dy``
    None without one; not with ``wrt_x0``).
    """
    B, W, _ = u.shape
    n, p = form.n, form.p
    sa, oa = form.split(theta)
    jac = sensitivities or wrt_x0
    first = int(jac_from)
    if not 0 <= first <= W:
        raise ValueError(f"jac_from must be between 0 and the window length {W}, got {first}.")
    if into is not None and wrt_x0:
        raise ValueError("into= is for the outputs and the parameters' Jacobian, not wrt_x0.")
    lim = np.broadcast_to(np.asarray(bound, dtype=float), (n,))
    if kernel_applies(form) and active_kernel() == "numba":
        S0 = None
        if jac:  # the parameters' columns only when asked; x0's identity after them
            P = (form.n_params if sensitivities else 0) + (n if wrt_x0 else 0)
            S0 = np.zeros((B, n, P))
            if wrt_x0:
                S0[:, :, P - n :] = np.eye(n)
        return run_windows(form, sa, oa, x0, u, S0, sensitivities, lim, states, first, into)
    P = form.n_params + (n if wrt_x0 else 0)
    x = np.array(x0, dtype=float)
    S = None
    if jac:
        S = np.zeros((B, n, P))
        if wrt_x0:
            S[:, :, P - n :] = np.eye(n)
    if into is not None:
        y, dy = into[0], (into[1] if jac else None)
    else:
        y, dy = np.empty((B, W, p)), (np.empty((B, W - first, p, P)) if jac else None)
    X = np.empty((B, W, n)) if states else None
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(W):
            if X is not None:
                X[:, k] = x
            y[:, k], dyk, x, S = form.evaluate(x, S, u[:, k], sa, oa)
            if jac and k >= first:
                dy[:, k - first] = dyk
            x, S = clip_states(x, S, lim)
    if jac and not sensitivities:
        dy = dy[..., form.n_params :]
    return y, dy, (X if states else x)


def window_residuals(
    form: Any, theta: np.ndarray, win: Windows, bound: Any, jac: bool, above: float | None = None
) -> tuple[np.ndarray, np.ndarray | None] | None:
    """Residuals (and Jacobian) of the windows after their burn-in, flattened.

    With ``above``, the windows run in batches (`STOP_FIRST`, in order), and the
    answer is None as soon as the batches' squared residuals pass ``above`` or are not
    finite: a trial the optimiser would reject whatever the other windows give. Each
    window is simulated as it would be in one pass (the compiled kernel gives each its
    own thread), into the same arrays, so what is returned is the same to the bit.
    """
    b = win.burn
    if above is None:
        y, dy, _ = simulate_windows(
            form, theta, win.x0, win.u, sensitivities=jac, bound=bound, jac_from=b
        )
        r = y[:, b:] - win.y[:, b:]
    else:
        out = _batches_below(form, theta, win, bound, jac, float(above))
        if out is None:
            return None
        r, dy = out
    r = r.reshape(-1)
    J = dy.reshape(len(r), -1) if jac else None  # its scored rows only: a view, no copy
    return r, J


def _batches_below(
    form: Any, theta: np.ndarray, win: Windows, bound: Any, jac: bool, above: float
) -> tuple[np.ndarray, np.ndarray | None] | None:
    """The windows' scored residuals (B, W - burn, p) and Jacobian batch by batch
    (`window_residuals`), or None once their squares so far pass ``above``."""
    B, W, p = win.y.shape
    b = win.burn
    y, r = np.empty((B, W, p)), np.empty((B, W - b, p))
    dy = np.empty((B, W - b, p, form.n_params)) if jac else None
    t = kernel_threads() if kernel_applies(form) else 1  # a batch keeps every thread busy
    size = t * max(1, -(-B // (STOP_FIRST * t)))
    total, a = 0.0, 0
    while a < B:
        sl = slice(a, min(a + size, B))
        simulate_windows(
            form, theta, win.x0[sl], win.u[sl], sensitivities=jac, bound=bound, jac_from=b,
            into=(y[sl], dy[sl] if jac else None),
        )  # fmt: skip
        r[sl] = y[sl, b:] - win.y[sl, b:]
        total += float(np.einsum("ijk,ijk->", r[sl], r[sl]))
        if not total <= above:  # past it, or not finite
            return None
        a, size = sl.stop, sl.stop  # each batch as many windows as those before it
    return r, dy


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
