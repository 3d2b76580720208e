"""The fit plan of the state form: its windows, and the held-out judgement a user's run makes.

`windows` cuts the estimation records into the stages' windows from the linear model's
settling time; `held_out_free_run` judges a candidate as a user runs it (its state from
the record's first samples, then one free run of the whole record, scored on the
held-out blocks); `window_state` is the fitted system's own initial-state estimator.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..dynamics._initial import WindowEstimator
from ..simulation._linear import (
    LinearStateSpace,
)
from ..simulation._windows import make_windows, simulate_windows
from ._settings import FitPlan, Settings

__all__ = [
    "BOUND_FACTOR",
    "BURN_RANGE",
    "BURN_SHARE",
    "INIT_PROTOCOL",
    "LONG_FACTOR",
    "SETTLED",
    "SHORT_WINDOW",
    "held_out_free_run",
    "protocol_window",
    "window_state",
    "windows",
]


#: The order search judges each linear model as a user runs one on a new record: its
#: state from the first 50 samples of each held-out block (the Silverbox protocol's init
#: window; EMPS uses 20; at most a quarter of a short block), then the free run. States
#: that so short a window cannot pin down (slow modes an integrator drifts with) count
#: against the order that has them.
INIT_PROTOCOL = 50

#: A mode has settled when it has decayed to this fraction: the burn-in of a window is the
#: slowest linear mode's settling time, so a window's start state has been forgotten by the
#: time its samples are scored.
SETTLED = 0.01

#: The burn-in is kept within these samples: at least 10 for fast systems, at most 500 so
#: that a nearly marginal mode does not make every window a whole record.
BURN_RANGE = (10, 500)

#: ... and within a quarter of the shortest estimation piece.
BURN_SHARE = 4

#: Short windows are twice the burn-in, and at least this long, so that a window holds
#: several periods of the dominant dynamics.
SHORT_WINDOW = 128

#: Long windows are this many short ones: the second stage fits behaviour over longer
#: horizons, where a short-window fit can still drift.
LONG_FACTOR = 8

#: States are clipped at this many times the range of the estimation states, so a trial
#: that diverges gives large finite residuals and is rejected instead of overflowing.
BOUND_FACTOR = 10.0


def held_out_free_run(
    form: Any, theta: np.ndarray, linear: Any, scaled: list, held: list, bound: float = np.inf
) -> float:
    """Held-out MSE as a user runs the model on a record like the estimation one: the
    state from the record's first samples (`protocol_window`, `window_state`), then one
    free run of the whole record, scored on its held-out blocks only.

    The interior block is reached after half the record and the tail after all of it, so
    a drift that takes thousands of samples (an integrating plant's) counts as it does on
    a test record, while a block simulated from its own first samples would hide it.
    The lagged form reads its state at the end of the init window from the measured lags
    and runs on from there.
    """
    errs = []
    for r in sorted({b.source for b in held}):
        U, Y = scaled[r].u, scaled[r].y
        w = max(protocol_window(len(Y)), form.n)
        x0 = window_state(form, theta, linear, U, Y, w)
        k0 = form.run_start(w)
        ys = simulate_windows(form, theta, x0[None], U[None, k0:], bound=bound)[0][0]
        ys = np.vstack([Y[:k0], ys])  # the init window itself, never a held-out block's
        errs += [np.mean((ys[b.span] - Y[b.span]) ** 2) for b in held if b.source == r]
    e = float(np.mean(errs))
    return e if np.isfinite(e) else np.inf


def protocol_window(n_block: int) -> int:
    """The init window the order search starts a held-out block of ``n_block`` from."""
    return min(INIT_PROTOCOL, n_block // 4)


def windows(
    s: Settings,
    lin: LinearStateSpace | None,
    est: list,
    held: list,
    states: list,
    scaled: list,
    radius: float | None = None,
) -> FitPlan:
    """The stages' windows, from the linear model's settling time (or from the spectral
    ``radius`` given, where there is no linear model: a given system's linearisation).

    The burn-in is the number of samples the slowest mode takes to decay to 1 %
    (10 to 500, and at most a quarter of the shortest estimation piece); short
    windows are twice that (at least 128) unless ``window`` is given, long ones 8
    times the short; both plus the burn-in, at most the shortest record. States
    are clipped at 10 times the smoothed states' range.
    """
    top = radius if radius is not None else np.abs(np.linalg.eigvals(lin.A)).max()
    rho = float(np.clip(top, 0.5, 0.999))
    settle = int(np.ceil(np.log(SETTLED) / np.log(rho)))
    span = min(e.n_samples for e in est)
    # each window's start state is re-estimated from its burn-in, so on a short record the
    # burn-in need not wait for the slowest mode: most of every window is scored
    burn = int(min(np.clip(settle, *BURN_RANGE), max(span // BURN_SHARE, BURN_RANGE[0])))
    short = int(s.window or max(2 * burn, SHORT_WINDOW))
    long_ = LONG_FACTOR * short
    short, long_ = min(short + burn, span), min(long_ + burn, span)
    bound = BOUND_FACTOR * max(float(np.abs(xs).max()) for xs in states)
    recs = [dataclasses.replace(e, x=states[e.source][e.span]) for e in est]
    hrecs = [dataclasses.replace(h, x=states[h.source][h.span]) for h in held]
    hspan = min(h.n_samples for h in held)
    hwin = min(long_, hspan)
    held_windows = make_windows(hrecs, hwin, min(burn, hwin // 2))  # half of it scored

    def initial_state(form: Any, theta: np.ndarray, U: np.ndarray, Y: np.ndarray, w: int):
        return window_state(form, theta, lin, U, Y, w)

    plan = FitPlan([(short, burn), (long_, burn)], recs, held_windows, bound, initial_state)
    plan.score = lambda form, theta: held_out_free_run(form, theta, lin, scaled, held, bound)
    return plan


def window_state(
    form: Any,
    theta: np.ndarray,
    linear: LinearStateSpace | None,
    U: np.ndarray,
    Y: np.ndarray,
    w: int,
) -> np.ndarray:
    """The (scaled) state that best explains the first ``w`` samples of scaled ``U``, ``Y``:
    the fitted system's own estimator (`WindowEstimator`), run on a candidate before it
    is a system."""
    return WindowEstimator(linear).estimate(form, theta, U, Y, w)
