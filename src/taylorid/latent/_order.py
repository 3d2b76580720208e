"""The order and horizon search of the state form: subspace models judged as a user runs them.

`OrderSearch` scores subspace models of each order and horizon on held-out data (the
state from each block's first samples, then the free run); `refined_order` refines the
chosen order's and the next order's candidates where the data allow, to choose between
them by held-out error.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from ..exceptions import DataError
from ..simulation._linear import (
    LinearStateSpace,
    StabilityWarning,
    balance_states,
    kalman_smoother,
)
from ..utils._memory import SHARE, available_memory
from ..utils._progress import labelled
from ._plan import protocol_window, windows
from ._settings import FitPlan, Settings
from ._stages import ROUND, passed_stress_test, refine
from ._taylor import MAX_TAYLOR_PARAMETERS, data_poor, state_form, taylor_start
from .subspace import projection, projection_bytes

__all__ = [
    "AUTO_ORDER_MAX",
    "AUTO_ORDER_START",
    "MIN_HORIZON",
    "ORDER_SAMPLES",
    "ORDER_TOLERANCE",
    "RADIUS",
    "Order",
    "OrderSearch",
    "horizon_grid",
    "linear_held_out",
    "order_plan",
    "refined_order",
]


#: The smallest subspace horizon tried: the usual N4SID rule is ``max(10, 2 n)``; the search
#: also tries twice and four times it (`horizon_grid`).
MIN_HORIZON = 10

#: ``max_order="auto"``: the order search scores 1 to 12 and doubles the range while the
#: best order lies in its upper half, up to 40 states.
AUTO_ORDER_START, AUTO_ORDER_MAX = 6, 40

#: The order chosen is the smallest whose held-out error is within 5 % of the best (or
#: within the error's standard uncertainty, where that is larger).
ORDER_TOLERANCE = 1.05

#: An order's linear model has n (n + m + p) parameters; the search tries none with
#: fewer than 5 scored samples (times outputs) per parameter.
ORDER_SAMPLES = 5

#: Subspace models are stabilised to this spectral radius.
RADIUS = 0.9999


@dataclasses.dataclass
class Order:
    """One order's start: its horizon, balanced linear model, smoothed states and windows;
    its Taylor structure with its start and their diagnostics (`taylor_start`), and the
    candidates refined while the order was chosen, ``{name: (form, theta, diagnostics)}``."""

    h: int
    lin: LinearStateSpace
    states: list
    plan: FitPlan
    taylor: tuple | None = None
    refined: dict = dataclasses.field(default_factory=dict)

    def errors(self) -> dict[str, float]:
        """The refined candidates' held-out MSEs, of those that passed the stress test."""
        return {
            k: float(d["held_out_mse"])
            for k, (_, _, d) in self.refined.items()
            if passed_stress_test(d)
        }


def refined_order(
    s: Settings, search: OrderSearch, n: int, scaled: list, est: list, held: list, quick: bool
) -> Order:
    """Order ``n`` with its linear model and, where the fit has Taylor terms and the data
    enough samples for them, its Taylor candidate refined by simulation error (`refine`),
    each judged as a user runs it (the held-out MSE in its diagnostics).

    A nonlinear plant's order is the one its nonlinear model needs: a hysteresis is a
    state that no linear model shows (the Bouc-Wen oscillator's linear models of 2 and 3
    states are within 10 %; their cubic models a factor of 16 apart once refined).
    ``quick``: one round (`ROUND` iterations) of the short windows' stage only, enough to
    show a halving; the plan keeps all its stages for a refinement in full.
    """
    h = search.best_horizon(n)
    order = Order(h, *order_plan(s, search.model(h, n), scaled, est, held))
    plan = order.plan
    if quick:
        s = dataclasses.replace(s, max_iter=min(s.max_iter, ROUND))
        plan = dataclasses.replace(plan, stages=plan.stages[:1])
    form, theta = state_form(s, order.lin, (), ())
    with labelled(candidate=f"linear, {n} states"):
        order.refined["linear"] = (form, *refine(s, form, theta, plan))
    if s.taylor_degrees or s.extra_terms:
        order.taylor = taylor_start(s, order.lin, s.taylor_degrees, est, order.states, plan)
        form, theta, _ = order.taylor
        if form.n_params <= MAX_TAYLOR_PARAMETERS and not data_poor(form, plan):
            with labelled(candidate=f"taylor, {n} states"):
                order.refined["taylor"] = (form, *refine(s, form, theta, plan))
    return order


def order_plan(
    s: Settings, lin: LinearStateSpace, scaled: list, est: list, held: list
) -> tuple[LinearStateSpace, list, FitPlan]:
    """An order's balanced linear model, smoothed states (every whole record) and windows."""
    states = [kalman_smoother(lin, rec.u, rec.y) for rec in scaled]
    lin, states, _ = balance_states(lin, states)  # white states: every direction scaled alike
    return lin, states, windows(s, lin, est, held, states, scaled)


class OrderSearch:
    """Linear models by horizon and order, each scored by its held-out simulation error.

    One projection per horizon serves every order (`projection`); a model's error
    is `linear_held_out`.
    """

    def __init__(self, us: list, ys: list, scaled: list, held: list, horizons: list[int]):
        self.scaled, self.held = scaled, held
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", StabilityWarning)  # said for the chosen order
            self.proj = {h: projection(us, ys, h) for h in horizons}
        self.errors: dict[int, dict[int, float]] = {h: {} for h in horizons}
        scored = sum((h.n_samples - protocol_window(h.n_samples)) * h.y.shape[1] for h in held)
        # the one-standard-error rule: a held-out MSE over N samples is uncertain by about
        # sqrt(2 / N) of itself (Gaussian errors), twice that for their correlation in time
        self.tolerance = max(ORDER_TOLERANCE, 1.0 + 2.0 * np.sqrt(2.0 / max(scored, 1)))
        self.models: dict[tuple[int, int], LinearStateSpace] = {}

    def model(self, h: int, n: int) -> LinearStateSpace:
        if (h, n) not in self.models:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", StabilityWarning)
                self.models[h, n] = self.proj[h].model(n, RADIUS)
        return self.models[h, n]

    def score(self, orders: range) -> None:
        """The held-out error of every order in ``orders`` at every horizon that allows it."""
        for h, proj in self.proj.items():
            for n in orders:
                if n <= proj.max_order and n not in self.errors[h]:
                    self.errors[h][n] = linear_held_out(self.model(h, n), self.scaled, self.held)

    def best_by_order(self) -> dict[int, float]:
        orders = sorted({n for e in self.errors.values() for n in e})
        return {n: min(e[n] for e in self.errors.values() if n in e) for n in orders}

    def best_horizon(self, n: int) -> int:
        self.score(range(n, n + 1))
        have = {h: e[n] for h, e in self.errors.items() if n in e}
        if not have:
            raise DataError(f"No block rows tried allow {n} states; give a larger block_rows.")
        return min(have, key=lambda h: have[h])

    def choose(self, top: int, grow: bool, most: int = AUTO_ORDER_MAX) -> tuple[int, int]:
        """The smallest order within `tolerance` of the best, and its best horizon.

        The tolerance is 5 %, or the held-out error's own uncertainty where that is
        larger (a short record: two blocks of 150 samples cannot tell 11 states from 2).

        With ``grow``, the orders up to twice ``top`` are scored, and the range doubles
        again while the order chosen so lies in its upper half (up to `AUTO_ORDER_MAX` and
        the horizons' limit, and ``most``, the data's: `ORDER_SAMPLES`): a record
        whose resonances need many states gets them, one that needs few stops at the
        first range.
        """
        limit = min(AUTO_ORDER_MAX, most, max(p.max_order for p in self.proj.values()))
        top = min(2 * top, limit) if grow else top

        def pick() -> int:
            best = self.best_by_order()
            e_min = min(best.values())
            return min(n for n, e in best.items() if e <= self.tolerance * e_min)

        self.score(range(1, top + 1))
        while grow and top < limit and pick() > top // 2:
            top = min(2 * top, limit)
            self.score(range(1, top + 1))
        n = pick()
        return n, self.best_horizon(n)

    def table(self) -> dict[str, dict[str, float]]:
        return {str(h): {str(n): float(v) for n, v in e.items()} for h, e in self.errors.items()}


def horizon_grid(top: int, short: int, n_samples: int, m: int, p: int) -> list[int]:
    """Block rows to try: the usual rule ``max(10, 2 n)`` and two and four times it.

    A lightly damped mode sampled 100 times per period needs far more block rows
    than the usual rule gives; which horizon suits the data is judged on held-out
    data with the orders. A horizon is tried only if the shortest piece holds it
    and its projection fits in memory.
    """
    h0 = max(MIN_HORIZON, 2 * top)
    grid = [h0]
    for h in (2 * h0, 4 * h0):
        fits = short >= 2 * h * (m + p) + 2 * h
        bytes_ = projection_bytes(n_samples, h, m, p)
        avail = available_memory()
        if fits and (avail is None or bytes_ <= SHARE * avail):
            grid.append(h)
    return grid


def linear_held_out(lin: LinearStateSpace, scaled: list, held: list) -> float:
    """Held-out simulation MSE of a linear model, each block started from the state its
    first samples give (`protocol_window`), scored after them; a block too short for
    that starts from the whole record's smoothed state."""
    errs, smoothed = [], {}
    for h in held:
        U, Y, sl, r = h.u, h.y, h.span, h.source
        w = protocol_window(len(Y))
        if w >= lin.n_states:  # as a user's record starts: from its first w samples
            x0 = kalman_smoother(lin, U[:w], Y[:w])[0]
        else:  # too short a block for that: from the whole record's smoothed state
            w = 0
            if r not in smoothed:  # one smoothing pass per record serves all its blocks
                smoothed[r] = kalman_smoother(lin, scaled[r].u, scaled[r].y)
            x0 = smoothed[r][sl.start]
        _, ysim = lin.simulate(U, x0)
        errs.append(np.mean((ysim[w:] - Y[w:]) ** 2))
    return float(np.mean(errs))
