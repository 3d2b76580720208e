"""How a `TaylorIOModel` fit starts: the linear model, the first Taylor terms, the windows.

State form: subspace identification (with the order chosen on held-out data
when asked), stabilised; the Kalman smoother's states; the Taylor terms by
least squares on those states (the paper's step), kept only if they simulate
better on held-out data than the linear model alone. It returns the forms,
their start parameters and the windows to optimise on. The lagged form starts
in `taylorid.latent._lagged`.
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any

import numpy as np

from ..basis._library import MonomialLibrary
from ..dynamics._initial import WindowEstimator
from ..exceptions import DataError
from ..simulation._linear import (
    LinearStateSpace,
    StabilityWarning,
    balance_states,
    d2c,
    kalman_smoother,
)
from ..simulation._windows import make_windows, simulate_windows, window_mse
from ..structures import StateSpaceStructure
from ..utils._memory import SHARE, available_memory
from ._settings import OVERRULE, FitPlan, Settings
from ._stages import ROUND, passed_stress_test, refine, start_excerpt
from .subspace import projection, projection_bytes

__all__ = [
    "held_out_free_run",
    "init_state",
    "lstsq_scaled",
    "state_space_bases",
    "window_state",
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
#: Fewer scored samples (times outputs) than this per parameter make a fit data-poor: then
#: Tikhonov-regularised Taylor candidates, of these strengths (relative to the scaled
#: outputs' unit variance), are refined too and judged on held-out data with the rest.
SAMPLES_PER_PARAMETER = 20
RIDGE_GRID = (1e-3, 1e-2)
#: The most parameters a Taylor candidate may have: each iteration factors a matrix of
#: this size, and a cubic basis over 12 states already has 6,700.
MAX_TAYLOR_PARAMETERS = 2000
#: The order search judges each linear model as a user runs one on a new record: its
#: state from the first 50 samples of each held-out block (the Silverbox protocol's init
#: window; EMPS uses 20; at most a quarter of a short block), then the free run. States
#: that so short a window cannot pin down (slow modes an integrator drifts with) count
#: against the order that has them.
INIT_PROTOCOL = 50
#: An order's linear model has n (n + m + p) parameters; the search tries none with
#: fewer than 5 scored samples (times outputs) per parameter.
ORDER_SAMPLES = 5
#: Subspace models are stabilised to this spectral radius.
RADIUS = 0.9999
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


def init_state(
    s: Settings, scaled: list, est: list, held: list, diag: dict[str, Any]
) -> tuple[dict[str, tuple[StateSpaceStructure, np.ndarray]], FitPlan, LinearStateSpace]:
    """The latent-state start: candidate structures with their start, windows, linear model.

    The candidates are ``"taylor"`` (the basis asked for) and, when that has
    terms beyond the linear part, ``"linear"`` (the linear model alone), each a
    structure with its start parameters; the fitting stages refine both on the
    same windows and the selection returns the better on held-out data.

    Subspace identification for every candidate order (one projection serves all),
    the order chosen on held-out data when ``n_states="auto"``; the Kalman
    smoother's states on every whole record; the Taylor terms by least squares on
    them (discrete time), kept only if their held-out simulation error beats the
    linear model's. ``diag`` gets the order table and the initialisation choice.
    """
    degs = s.taylor_degrees
    m, p = s.n_inputs, s.n_outputs
    head = start_excerpt(est)  # a long record's start reads its first START_SAMPLES
    us, ys = [e[0] for e in head], [e[1] for e in head]
    diag["start_samples"] = sum(len(y) for y in ys)
    auto = s.n_states == "auto"
    top = (s.max_order if s.max_order != "auto" else AUTO_ORDER_START) if auto else s.n_states
    short, n_samples = min(len(y) for y in ys), sum(len(y) for y in ys)
    horizons = [s.horizon] if s.horizon else horizon_grid(top, short, n_samples, m, p)
    need = 2 * horizons[0] * (m + p) + 2 * horizons[0]
    if short < need:
        raise DataError(
            f"The estimation record has {short} samples (after holding out "
            f"{s.validation_fraction:.0%}): too short for {top} states with horizon "
            f"{horizons[0]} (need {need}). Give more data, fewer states or a smaller horizon."
        )
    search = OrderSearch(us, ys, scaled, held, horizons)
    orders: dict[int, _Order] = {}
    if auto:
        fits = [n for n in range(1, AUTO_ORDER_MAX + 1)
                if n * (n + m + p) * ORDER_SAMPLES <= n_samples * p]  # fmt: skip
        n_data = max(fits, default=1)
        grow = s.max_order == "auto"
        pick, h = search.choose(min(top, n_data) if grow else top, grow=grow, most=n_data)
        diag["order_selection"] = {str(k): float(v) for k, v in search.best_by_order().items()}
        orders[pick] = _refined_order(s, search, pick, scaled, est, held, False)
        if pick + 1 <= n_data:  # a quick refinement: a halving shows in a round
            orders[pick + 1] = _refined_order(s, search, pick + 1, scaled, est, held, True)
        errors = {k: o.errors() for k, o in orders.items()}
        diag["order_refinement"] = {str(k): e for k, e in errors.items()}
        best = {k: min(e.values(), default=np.inf) for k, e in errors.items()}
        if pick + 1 in best and best[pick + 1] < OVERRULE * best[pick]:
            pick += 1
            orders[pick].refined = {}  # refined quickly: the selection refines them in full
        h = orders[pick].h
    else:
        pick = int(s.n_states)
        h = search.best_horizon(pick)
    diag["horizon_selection"] = search.table()
    diag["horizon"] = int(h)
    if search.model(h, pick).stabilised:
        warnings.warn(
            f"The linear initial model of order {pick} was unstable and has been stabilised "
            "(eigenvalues reflected inside the unit circle).",
            StabilityWarning,
            stacklevel=3,
        )
    diag["n4sid_singular_values"] = search.model(h, pick).singular_values[: 2 * pick + 2].tolist()
    order = orders.get(pick) or _Order(h, *_order_plan(s, search.model(h, pick), scaled, est, held))
    lin, states, prep = order.lin, order.states, order.plan
    n = lin.n_states
    if s.branches or s.hysteresis:
        prep.branch_directions = branch_directions(lin, prep.records)
    form, start, diag["initialisation"] = order.taylor or _taylor_start(
        s, lin, degs, est, states, prep
    )
    only_linear = {"linear": _state_form(s, lin, (), ())}
    prep.refined.update(order.refined)  # refined already, when the order was chosen
    if len(degs) > 1:  # if no Taylor candidate beats the linear one: all degrees but the top
        low, low_start, _ = _taylor_start(s, lin, degs[:-1], est, states, prep)
        name = f"taylor, degrees {(1, *degs[:-1])}"
        if _data_poor(low, prep):  # regularised, as below
            ridge = (RIDGE_GRID[-1], term_scales(low, prep.records))
            prep.fallbacks[f"{name}, ridge {RIDGE_GRID[-1]:g}"] = (low, low_start, ridge)
        elif low.n_params <= MAX_TAYLOR_PARAMETERS:
            prep.fallbacks[name] = (low, low_start)
    if not (degs or s.extra_terms):  # the basis asked for is the linear model
        return only_linear, prep, lin
    if form.n_params > MAX_TAYLOR_PARAMETERS:
        warnings.warn(
            f"The Taylor basis of degrees {s.degrees} over {n} states and {m} input(s) has "
            f"{form.n_params} parameters, more than the {MAX_TAYLOR_PARAMETERS} a "
            "simulation-error fit refines here: only the linear model is refined. Give "
            "n_states= (fewer states) or lower degrees for Taylor terms.",
            UserWarning,
            stacklevel=3,
        )
        diag["taylor_skipped"] = int(form.n_params)
        return only_linear, prep, lin
    candidates = {**only_linear, "taylor": (form, start)}
    if _data_poor(form, prep):  # regularised ones too
        w = term_scales(form, prep.records)
        for alpha in RIDGE_GRID:
            candidates[f"taylor, ridge {alpha:g}"] = (form, start, (alpha, w))
    return candidates, prep, lin


def _taylor_start(
    s: Settings, lin: LinearStateSpace, degs: tuple[int, ...], est: list, states: list, prep: Any
) -> tuple[StateSpaceStructure, np.ndarray, dict[str, Any]]:
    """The structure of ``degs`` and its start: the linear model, or least squares on the
    smoothed states (discrete time), whichever simulates the held-out windows better."""
    form, theta = _state_form(s, lin, degs, s.extra_terms)
    starts = {"linear": theta}
    if s.time == "discrete":
        starts["least squares on smoothed states"] = states_least_squares(
            s, form, start_excerpt(est), states
        )
    scores = {k: window_mse(form, th, prep.held, prep.bound) for k, th in starts.items()}
    start = min(scores, key=lambda k: scores[k])
    return form, starts[start], {"held_out_mse": scores, "chosen": start}


def _order_plan(
    s: Settings, lin: LinearStateSpace, scaled: list, est: list, held: list
) -> tuple[LinearStateSpace, list, FitPlan]:
    """An order's balanced linear model, smoothed states (every whole record) and windows."""
    states = [kalman_smoother(lin, U, Y) for U, Y in scaled]
    lin, states, _ = balance_states(lin, states)  # white states: every direction scaled alike
    return lin, states, windows(s, lin, est, held, states, scaled)


@dataclasses.dataclass
class _Order:
    """One order's start: its horizon, balanced linear model, smoothed states and windows;
    its Taylor structure with its start and their diagnostics (`_taylor_start`), and the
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


def _refined_order(
    s: Settings, search: OrderSearch, n: int, scaled: list, est: list, held: list, quick: bool
) -> _Order:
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
    order = _Order(h, *_order_plan(s, search.model(h, n), scaled, est, held))
    plan = order.plan
    if quick:
        s = dataclasses.replace(s, max_iter=min(s.max_iter, ROUND))
        plan = dataclasses.replace(plan, stages=plan.stages[:1])
    form, theta = _state_form(s, order.lin, (), ())
    order.refined["linear"] = (form, *refine(s, form, theta, plan))
    if s.taylor_degrees or s.extra_terms:
        order.taylor = _taylor_start(s, order.lin, s.taylor_degrees, est, order.states, plan)
        form, theta, _ = order.taylor
        if form.n_params <= MAX_TAYLOR_PARAMETERS and not _data_poor(form, plan):
            order.refined["taylor"] = (form, *refine(s, form, theta, plan))
    return order


def _data_poor(form: StateSpaceStructure, plan: FitPlan) -> bool:
    """Fewer than `SAMPLES_PER_PARAMETER` scored samples (times outputs) per parameter."""
    scored = sum(len(y) for _, y, _ in plan.records) * form.p
    return form.n_params * SAMPLES_PER_PARAMETER > scored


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
    for r in sorted({b[3] for b in held}):
        U, Y = scaled[r]
        w = max(protocol_window(len(Y)), form.n)
        x0 = window_state(form, theta, linear, U, Y, w)
        k0 = form.run_start(w)
        ys = simulate_windows(form, theta, x0[None], U[None, k0:], bound=bound)[0][0]
        ys = np.vstack([Y[:k0], ys])  # the init window itself, never a held-out block's
        errs += [np.mean((ys[sl] - Y[sl]) ** 2) for _, _, sl, rr in held if rr == r]
    e = float(np.mean(errs))
    return e if np.isfinite(e) else np.inf


def branch_directions(lin: LinearStateSpace, records: list) -> np.ndarray:
    """Where branches start (n + m, r): along each output ``[C D]``, each output's change
    over a sample ``[C (A - I), C B]`` (a velocity: friction) and each input (its
    saturation), each scaled to unit deviation on the estimation data."""
    n, m = lin.n_states, lin.B.shape[1]
    rate = np.hstack([lin.C @ (lin.A - np.eye(n)), lin.C @ lin.B])
    V = np.vstack([np.hstack([lin.C, lin.D]), rate, np.eye(m, n + m, n)]).T
    Z = np.vstack([np.hstack([X, U]) for U, _, X in records])
    sd = np.std(Z @ V, axis=0)
    return V / np.where(sd > 1e-12, sd, 1.0)


def term_scales(form: StateSpaceStructure, records: list) -> np.ndarray:
    """Each parameter's term scale (its basis column's RMS on the estimation data); 0 for
    the linear part and the constant, which the regularisation leaves free."""
    Zf = np.vstack([np.hstack([X, U]) for U, _, X in records])
    Zg = np.vstack([np.hstack([X, U]) if form.feedthrough else X for U, _, X in records])
    scales = []
    for lib, Z, cols in ((form.lib_f, Zf, form._cf), (form.lib_g, Zg, form._cg)):
        rms = np.sqrt(np.mean(lib.transform(Z) ** 2, axis=0))
        degree = np.r_[lib.powers_.sum(axis=1), np.full(len(lib.terms_), 2)]
        scales.append(np.where(degree > 1, rms, 0.0)[cols])
    return np.concatenate(scales)


def _state_form(
    s: Settings, lin: LinearStateSpace, degs: tuple[int, ...], terms: Any
) -> tuple[StateSpaceStructure, np.ndarray]:
    """The state-space structure of these degrees and terms, holding the linear model."""
    n, m, p = lin.n_states, s.n_inputs, s.n_outputs
    lib_f, lib_g = state_space_bases(
        n, m, degs, s.include_bias, terms, s.feedthrough, s.nonlinear_output
    )
    F, G = linear_coefficients(s, lin, lib_f, lib_g)
    form = StateSpaceStructure(
        n,
        m,
        p,
        lib_f,
        lib_g,
        F,
        G,
        np.ones_like(F, dtype=bool),
        np.ones_like(G, dtype=bool),
        continuous=s.time == "continuous",
        dt=s.dt,
        substeps=int(s.substeps),
        feedthrough=bool(s.feedthrough),
    )
    return form, form.pack(F, G)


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
        scored = sum((len(Y) - protocol_window(len(Y))) * Y.shape[1] for _, Y, _, _ in held)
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
            raise DataError(f"No horizon tried allows {n} states; give a larger horizon.")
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


def state_space_bases(
    n: int,
    m: int,
    taylor_degrees: tuple[int, ...],
    bias: bool,
    terms: Any,
    feedthrough: bool,
    nonlinear_output: bool,
) -> tuple[MonomialLibrary, MonomialLibrary]:
    """The bases of ``f`` (over ``[x, u]``) and ``g`` (over ``[x, u]`` or ``x``).

    The one place they are built: the fit and the model-file reader both call it,
    so a file always gets the basis it was fitted with.
    """
    degs = (1, *taylor_degrees)
    lib_f = MonomialLibrary(degs, bias, list(terms or ()) or None).build(n + m)
    lib_g = MonomialLibrary(degs if nonlinear_output else (1,), bias)
    return lib_f, lib_g.build(n + (m if feedthrough else 0))


def linear_held_out(lin: LinearStateSpace, scaled: list, held: list) -> float:
    """Held-out simulation MSE of a linear model, each block started from the state its
    first samples give (`protocol_window`), scored after them; a block too short for
    that starts from the whole record's smoothed state."""
    errs, smoothed = [], {}
    for U, Y, sl, r in held:
        w = protocol_window(len(Y))
        if w >= lin.n_states:  # as a user's record starts: from its first w samples
            x0 = kalman_smoother(lin, U[:w], Y[:w])[0]
        else:  # too short a block for that: from the whole record's smoothed state
            w = 0
            if r not in smoothed:  # one smoothing pass per record serves all its blocks
                smoothed[r] = kalman_smoother(lin, *scaled[r])
            x0 = smoothed[r][sl.start]
        _, ysim = lin.simulate(U, x0)
        errs.append(np.mean((ysim[w:] - Y[w:]) ** 2))
    return float(np.mean(errs))


def protocol_window(n_block: int) -> int:
    """The init window the order search starts a held-out block of ``n_block`` from."""
    return min(INIT_PROTOCOL, n_block // 4)


def linear_coefficients(
    s: Settings, lin: LinearStateSpace, lib_f: MonomialLibrary, lib_g: MonomialLibrary
) -> tuple[np.ndarray, np.ndarray]:
    """``F``, ``G`` holding the linear model in the bases' degree-1 columns (zeros elsewhere).

    Continuous time takes the continuous ``(A, B)`` whose zero-order-hold
    discretisation is the subspace model's.
    """
    n, p = lin.n_states, s.n_outputs
    F = np.zeros((n, lib_f.n_output_features_))
    G = np.zeros((p, lib_g.n_output_features_))
    A, B = (lin.A, lin.B) if s.time == "discrete" else d2c(lin, s.dt)
    lin_f = lib_f.linear_columns_
    lin_g = lib_g.linear_columns_
    F[:, lin_f] = np.hstack([A, B])
    G[:, lin_g] = np.hstack([lin.C, lin.D])[:, : len(lin_g)]
    return F, G


def states_least_squares(
    s: Settings, form: StateSpaceStructure, est: list, states: list
) -> np.ndarray:
    """The paper's step on estimated states: regress x[k+1] and y[k] on the bases."""
    Zf, Xn, Zg, Yk = [], [], [], []
    for U, Y, sl, r in est:
        X = states[r][sl]
        Zf.append(np.hstack([X[:-1], U[:-1]]))
        Xn.append(X[1:])
        Zg.append(np.hstack([X, U]) if s.feedthrough else X)
        Yk.append(Y)
    F = lstsq_scaled(form.lib_f.transform(np.vstack(Zf)), np.vstack(Xn))
    G = lstsq_scaled(form.lib_g.transform(np.vstack(Zg)), np.vstack(Yk))
    return form.pack(F, G)


def windows(
    s: Settings, lin: LinearStateSpace, est: list, held: list, states: list, scaled: list
) -> FitPlan:
    """The stages' windows, from the linear model's settling time.

    The burn-in is the number of samples the slowest mode takes to decay to 1 %
    (10 to 500, and at most a quarter of the shortest estimation piece); short
    windows are twice that (at least 128) unless ``window`` is given, long ones 8
    times the short; both plus the burn-in, at most the shortest record. States
    are clipped at 10 times the smoothed states' range.
    """
    rho = float(np.clip(np.abs(np.linalg.eigvals(lin.A)).max(), 0.5, 0.999))
    settle = int(np.ceil(np.log(SETTLED) / np.log(rho)))
    span = min(len(e[1]) for e in est)
    # each window's start state is re-estimated from its burn-in, so on a short record the
    # burn-in need not wait for the slowest mode: most of every window is scored
    burn = int(min(np.clip(settle, *BURN_RANGE), max(span // BURN_SHARE, BURN_RANGE[0])))
    short = int(s.window or max(2 * burn, SHORT_WINDOW))
    long_ = LONG_FACTOR * short
    short, long_ = min(short + burn, span), min(long_ + burn, span)
    bound = BOUND_FACTOR * max(float(np.abs(xs).max()) for xs in states)
    recs = [(U, Y, states[r][sl]) for U, Y, sl, r in est]
    hrecs = [(U, Y, states[r][sl]) for U, Y, sl, r in held]
    hspan = min(len(h[1]) for h in held)
    hwin = min(long_, hspan)
    held_windows = make_windows(hrecs, hwin, min(burn, hwin // 2))  # half of it scored

    def initial_state(form: Any, theta: np.ndarray, U: np.ndarray, Y: np.ndarray, w: int):
        return window_state(form, theta, lin, U, Y, w)

    plan = FitPlan([(short, burn), (long_, burn)], recs, held_windows, bound, initial_state)
    plan.score = lambda form, theta: held_out_free_run(form, theta, lin, scaled, held, bound)
    return plan


def lstsq_scaled(Phi: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Coefficients (targets, columns) by column-scaled least squares."""
    s = np.sqrt(np.mean(Phi**2, axis=0))
    s = np.where(s > 0, s, 1.0)
    coef = np.linalg.lstsq(Phi / s, T, rcond=None)[0]
    return (coef / s[:, None]).T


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
