"""Levenberg-Marquardt with column scaling and early stopping on held-out data.

The optimiser of `TaylorIOModel`'s simulation-error stages and of the
initial-state estimates of its windows (`refine_simulation_error` uses SciPy's
trust region on the same exact Jacobians).
``fun(theta, jac)`` gives the residuals and, when asked, their exact Jacobian;
the Jacobian is computed at accepted points, and with a first trial likely to be one.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from ..utils._threads import gram

__all__ = [
    "DampedSystem",
    "JacobianSchedule",
    "Trace",
    "levenberg_marquardt",
    "levenberg_marquardt_sums",
    "residual_sums",
]

#: Damping trials per iteration before giving up: the damping grows by 4**12, about 1.7e7.
MAX_DAMPING_TRIALS = 12
#: Damping factor after a rejected trial, and divisor after an accepted one (Nielsen's
#: asymmetric update: raise fast, lower slowly, so an accepted step is rarely followed by
#: a rejected one).
DAMPING_UP, DAMPING_DOWN = 4.0, 3.0
#: With ``stops_early``, a trial's ``sums`` may stop once ``r'r`` passes the cost to beat by
#: this share of it: far above the rounding of a sum of 10^7 squares computed in another
#: order, so a trial stopped early is one the whole sum would reject too.
EARLY_MARGIN = 1e-8
#: An eigendecomposition of the ``P x P`` Gauss-Newton matrix costs about this many times
#: ``P^3`` flops, and the Gram product ``J'J`` of ``N`` residuals ``N P^2``: where the first
#: is the larger (``P > N / EIGH_FLOPS``: a data-poor fit, 430 parameters on 1,200
#: residuals), each damping is factorised by Cholesky instead (`DampedSystem`).
EIGH_FLOPS = 9.0


@dataclass
class JacobianSchedule:
    """When a first trial carries the Gauss-Newton sums: where that is expected to cost less.

    After an iteration whose first trial was accepted, the next first trial can be
    evaluated with its Jacobian: one pass instead of two if it is accepted, a Jacobian
    thrown away if not. With ``p`` the share of such trials accepted so far and ``S``,
    ``J`` the seconds of a pass without and with the Jacobian, carrying it saves ``p S``
    and wastes ``(1 - p)(J - S)`` on average: it is carried while ``p > 1 - S / J``. A
    small model's Jacobian costs a few passes and most first trials are accepted; a
    large one's costs ten (Bouc-Wen's hysteretic candidate: 150 ms against 25), where
    four in ten are rejected. Only the schedule changes: the iterates are the same.
    One schedule serves the rounds of one stage (the same windows and model).
    """

    tried: int = 0
    accepted: int = 0
    jac: list[float] = field(default_factory=list)
    sim: list[float] = field(default_factory=list)

    def carry(self) -> bool:
        """Whether the next first trial (after an accepted one) carries the Jacobian."""
        if not (self.jac and self.sim):
            return True  # unmeasured: carry, as a small model wants
        p = (self.accepted + 1) / (self.tried + 2)
        return p > 1.0 - float(np.median(self.sim)) / float(np.median(self.jac))

    def first_trial(self, accepted: bool) -> None:
        """Record a first trial after an accepted one."""
        self.tried += 1
        self.accepted += bool(accepted)

    def timed(self, jac: bool, seconds: float) -> None:
        """Record a whole pass's seconds (with the Jacobian or without)."""
        (self.jac if jac else self.sim).append(seconds)


class DampedSystem:
    """The damped normal equations ``(H + lam I) x = g`` of one iteration (``H`` the
    column-scaled Gauss-Newton matrix), for each damping ``lam`` tried.

    ``cholesky=False``: one eigendecomposition (about ``9 P^3`` flops) serves every
    damping, with ``H``'s negative rounding eigenvalues taken as zero. ``cholesky=True``:
    one Cholesky factorisation per damping (``P^3 / 3``; 5 to 11 times less than the
    eigendecomposition, measured at 150 to 2,000 parameters), for the fits where the
    eigendecomposition would outweigh the rest of the iteration (`EIGH_FLOPS`). Where
    rounding leaves ``H + lam I`` not positive definite (a rank-deficient ``H``, a tiny
    ``lam``), the eigendecomposition solves, computed then and kept.

    Examples
    --------
    >>> H = np.array([[2.0, 1.0], [1.0, 2.0]]); g = np.array([1.0, 0.0])
    >>> x = DampedSystem(H, g, cholesky=True).solve(1.0)
    >>> bool(np.allclose(x, np.linalg.solve(H + np.eye(2), g)))
    True
    >>> bool(np.allclose(DampedSystem(H, g, cholesky=False).solve(1.0), x))
    True
    """

    def __init__(self, H: np.ndarray, g: np.ndarray, cholesky: bool) -> None:
        self.H, self.g, self.cholesky = H, g, cholesky
        self._eig = None if cholesky else self._eigen()

    def solve(self, lam: float) -> np.ndarray:
        """``x`` of ``(H + lam I) x = g``."""
        if self.cholesky:
            A = self.H.copy()
            A[np.diag_indices_from(A)] += lam
            try:
                factor = scipy.linalg.cho_factor(A, check_finite=False)
            except np.linalg.LinAlgError:
                factor = None
            if factor is not None and np.all(np.isfinite(factor[0])):
                return scipy.linalg.cho_solve(factor, self.g, check_finite=False)
        if self._eig is None:
            self._eig = self._eigen()
        w, V, gs = self._eig
        return V @ (gs / (np.maximum(w, 0.0) + lam))

    def _eigen(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``H``'s eigenvalues and vectors and ``g`` in their basis: what every damping's
        solve by the eigendecomposition shares."""
        w, V = np.linalg.eigh(self.H)
        return w, V, V.T @ self.g


@dataclass
class Trace:
    """What the optimiser did: costs per iteration, held-out costs, timings."""

    cost: list[float] = field(default_factory=list)
    held_out: list[float] = field(default_factory=list)
    seconds_per_iteration: list[float] = field(default_factory=list)
    best_iteration: int = 0
    stopped: str = ""
    jacobians: int = 0
    iterates: list[np.ndarray] = field(default_factory=list)  # the start, then each accepted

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
            "jacobians": self.jacobians,
        }


def levenberg_marquardt(
    fun: Callable[[np.ndarray, bool], tuple[np.ndarray, np.ndarray | None]],
    theta0: np.ndarray,
    **options: Any,
) -> tuple[np.ndarray, Trace]:
    """Minimise ``|r(theta)|^2`` by Levenberg-Marquardt with column scaling.

    ``fun(theta, jac)`` returns the residuals and, with ``jac``, their
    Jacobian; `levenberg_marquardt_sums` does the work on ``r'r``, ``J'J`` and
    ``J'r``, which is all it needs, and takes the ``options`` (``held_out``,
    ``max_iter``, ``patience``, ``rtol``, ``ridge``; see there).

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

    def sums(th: np.ndarray, jac: bool) -> tuple[float, np.ndarray | None, np.ndarray | None]:
        r, J = fun(th, jac)
        return residual_sums(r, J if jac else None)

    return levenberg_marquardt_sums(sums, theta0, **options)


def residual_sums(
    r: np.ndarray, J: np.ndarray | None
) -> tuple[float, np.ndarray | None, np.ndarray | None]:
    """``(r'r, J'J, J'r)`` of residuals and their Jacobian; ``(r'r, None, None)`` without
    one. ``r'r`` is infinite where a residual is not finite (a diverging trial). Inside
    `one_blas_thread`, the same bits for any number of threads (`gram`)."""
    rr = float(r @ r) if np.all(np.isfinite(r)) else np.inf
    return (rr, None, None) if J is None else (rr, *gram(J, r))


def levenberg_marquardt_sums(
    sums: Callable[[np.ndarray, bool], tuple[float, np.ndarray | None, np.ndarray | None]],
    theta0: np.ndarray,
    *,
    held_out: Callable[[np.ndarray], float] | None = None,
    max_iter: int = 100,
    patience: int = 10,
    rtol: float = 1e-7,
    ridge: np.ndarray | None = None,
    stops_early: bool = False,
    schedule: JacobianSchedule | None = None,
    n_residuals: int | None = None,
) -> tuple[np.ndarray, Trace]:
    """Levenberg-Marquardt on the sums ``(r'r, J'J, J'r)`` that ``sums(theta, jac)`` gives.

    Sums over row blocks are all the method needs, so the rows (a simulation
    window's residuals) can be computed a chunk at a time, or on a cluster
    (`taylorid.dynamics._sums.WindowSums`), and never held at once. Without
    ``jac``, ``sums`` returns ``(r'r, None, None)``, ``r'r`` infinite where a
    residual is not finite.

    Each iteration solves the damped normal equations of the scaled Gauss-Newton
    matrix through one eigendecomposition, so several damping values cost little, or,
    where ``n_residuals`` (the rows of ``J``) says that would outweigh the Gram
    product (`EIGH_FLOPS`), one Cholesky factorisation per damping (`DampedSystem`); a
    trial that is not finite or not better is
    rejected and the damping raised. Trials are judged on ``r'r`` alone. The
    Gauss-Newton sums are computed at the point accepted: in the same pass as the
    first trial of an iteration when the previous iteration's first trial was
    accepted (then it usually is again) and ``schedule`` (a `JacobianSchedule`, by
    default a new one) expects that to cost less, else after the trial that is. With
    ``held_out``, the
    returned parameters are those of the best held-out cost seen, and the loop stops
    after ``patience`` iterations without improving it. ``ridge`` (one weight per
    parameter) adds Tikhonov regularisation toward zero: the cost becomes
    ``|r|^2 + |ridge * theta|^2`` (the held-out cost is not penalised).
    With ``stops_early``, trials call ``sums(theta, jac, above)``: ``above`` is an
    ``r'r`` past which the trial is rejected whatever the rest of the sum, so ``sums``
    may stop there and return ``(inf, None, None)`` (`WindowSums` does, after the windows
    that show it); the iterates are the same as without.

    Examples
    --------
    >>> A = np.array([[1.0, 0.0], [1.0, 1.0], [1.0, 2.0]]); b = np.array([1.0, 2.0, 2.0])
    >>> def sums(th, jac):
    ...     r = A @ th - b
    ...     return (r @ r, A.T @ A, A.T @ r) if jac else (r @ r, None, None)
    >>> th, tr = levenberg_marquardt_sums(sums, np.zeros(2))
    >>> bool(np.allclose(th, np.linalg.lstsq(A, b, rcond=None)[0], atol=1e-6))
    True
    """
    theta = np.array(theta0, dtype=float)
    p2 = np.zeros_like(theta) if ridge is None else np.asarray(ridge, float) ** 2
    cholesky = n_residuals is not None and EIGH_FLOPS * theta.size > n_residuals

    def total(rr: float, th: np.ndarray) -> float:
        return float(rr + p2 @ th**2) if np.isfinite(rr) else np.inf

    schedule = JacobianSchedule() if schedule is None else schedule

    def timed(th: np.ndarray, jac: bool, *above: float) -> tuple:
        t = time.perf_counter()
        out = sums(th, jac, *above)
        if out[0] < np.inf:  # a whole pass (not one stopped early)
            schedule.timed(jac, time.perf_counter() - t)
        return out

    rr, H0, Jr = timed(theta, True)
    cost = total(rr, theta)
    trace = Trace(cost=[cost], jacobians=1, iterates=[theta.copy()])
    best = theta.copy()
    best_val = held_out(theta) if held_out is not None else cost
    trace.held_out.append(best_val)
    lam, stall, since_best, first_accepted = 1e-3, 0, 0, True
    for it in range(1, max_iter + 1):
        t0 = time.perf_counter()
        g = Jr + p2 * theta
        H = np.array(H0, dtype=float)
        H[np.diag_indices_from(H)] += p2
        d = np.sqrt(np.maximum(np.diag(H), 1e-300))
        damped = DampedSystem(H / np.outer(d, d), g / d, cholesky)
        accepted, sums_new = False, None
        for trial_no in range(MAX_DAMPING_TRIALS):
            step = -damped.solve(lam) / d
            trial = theta + step
            # the first trial after an accepted first trial carries its Gauss-Newton sums
            # (one pass instead of two when it is accepted again); later ones r'r only
            after_accepted = trial_no == 0 and first_accepted
            with_jac = after_accepted and schedule.carry()
            if stops_early:  # past this r'r, total(r'r, trial) >= cost: rejected
                above = cost - float(p2 @ trial**2) + EARLY_MARGIN * cost
                out = timed(trial, with_jac, above)
            else:
                out = timed(trial, with_jac)
            trace.jacobians += with_jac
            c_new = total(out[0], trial)
            if after_accepted:
                schedule.first_trial(c_new < cost)
            if c_new < cost:
                accepted, sums_new = True, (out if with_jac else None)
                break
            lam *= DAMPING_UP
        if not accepted:
            trace.stopped = "no decrease at the largest damping"
            break
        first_accepted = trial_no == 0
        lam = max(lam / DAMPING_DOWN, 1e-12)
        rel = (cost - c_new) / max(cost, 1e-300)
        if sums_new is None:  # the Gauss-Newton sums, at the accepted point
            sums_new = timed(trial, True)
            trace.jacobians += 1
        _, H0, Jr = sums_new
        theta, cost = trial, c_new
        trace.cost.append(cost)
        trace.iterates.append(theta)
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
