"""How a `TaylorIOModel` fit starts: the linear model, the first Taylor terms, the windows.

State form: subspace identification (with the order chosen on held-out data
when asked), stabilised; the Kalman smoother's states; the Taylor terms by
least squares on those states (the paper's step), kept only if they simulate
better on held-out data than the linear model alone. It returns the forms,
their start parameters and the windows to optimise on. The lagged form starts
in `taylorid.latent._lagged`.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ..exceptions import DataError
from ..simulation._linear import (
    LinearStateSpace,
    StabilityWarning,
)
from ..structures import StateSpaceStructure
from ..utils._progress import say
from ._blocks import CASCADE
from ._budget import out_of_time
from ._internal import internal_signal, on_output, signal_order, with_signal
from ._order import (
    AUTO_ORDER_MAX,
    AUTO_ORDER_START,
    ORDER_SAMPLES,
    Order,
    OrderSearch,
    horizon_grid,
    order_plan,
    refined_order,
)
from ._settings import OVERRULE, FitPlan, Settings
from ._stages import start_excerpt
from ._taylor import (
    MAX_TAYLOR_PARAMETERS,
    RIDGE_GRID,
    branch_directions,
    data_poor,
    state_form,
    taylor_start,
    term_scales,
)

__all__ = ["init_state"]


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
    us, ys = [e.u for e in head], [e.y for e in head]
    diag["start_samples"] = sum(len(y) for y in ys)
    diag["held_out_samples"] = sum(h.n_samples for h in held)
    auto = s.n_states == "auto"
    top = (s.max_order if s.max_order != "auto" else AUTO_ORDER_START) if auto else s.n_states
    short, n_samples = min(len(y) for y in ys), sum(len(y) for y in ys)
    horizons = [s.block_rows] if s.block_rows else horizon_grid(top, short, n_samples, m, p)
    need = 2 * horizons[0] * (m + p) + 2 * horizons[0]
    if short < need:
        raise DataError(
            f"The estimation record has {short} samples (after holding out "
            f"{s.validation_fraction:.0%}): too short for {top} states with block_rows="
            f"{horizons[0]} (need {need}). Give more data, fewer states or fewer block rows."
        )
    signal = None
    if s.internal_start:  # an output even in the states: the linear part from u to v
        signal = internal_signal(scaled, est)
        if signal is None:
            raise DataError("The record shows no internal signal of an even output map.")
        diag["internal_signal"] = signal[1]
        us, ys = [e.u for e in head], [e.y for e in with_signal(head, signal[0])]
    on_v = (lambda recs: recs) if signal is None else (lambda recs: with_signal(recs, signal[0]))
    search = OrderSearch(us, ys, on_v(scaled), on_v(held), horizons)
    orders: dict[int, Order] = {}
    if auto:
        fits = [n for n in range(1, AUTO_ORDER_MAX + 1)
                if n * (n + m + p) * ORDER_SAMPLES <= n_samples * p]  # fmt: skip
        n_data = max(fits, default=1)
        grow = s.max_order == "auto"
        pick, h = search.choose(min(top, n_data) if grow else top, grow=grow, most=n_data)
        diag["order_selection"] = {str(k): float(v) for k, v in search.best_by_order().items()}
        if signal is None:  # refined against y: not where the search ran on v
            pick = _refined_pick(s, search, pick, n_data, scaled, est, held, orders, diag)
        else:
            pick = signal_order(search.best_by_order())
            h = search.best_horizon(pick)
        h = orders[pick].h if pick in orders else h
    else:
        pick = int(s.n_states)
        h = search.best_horizon(pick)
    diag["block_rows_selection"] = search.table()
    diag["block_rows"] = int(h)
    say("order", n_states=int(pick), block_rows=int(h))
    if search.model(h, pick).stabilised:
        warnings.warn(
            f"The linear initial model of order {pick} was unstable and has been stabilised "
            "(eigenvalues reflected inside the unit circle).",
            StabilityWarning,
            stacklevel=3,
        )
    diag["n4sid_singular_values"] = search.model(h, pick).singular_values[: 2 * pick + 2].tolist()
    lin0 = search.model(h, pick)
    lin0 = lin0 if signal is None else on_output(lin0, scaled, est)  # C, D refitted on y
    order = orders.get(pick) or Order(h, *order_plan(s, lin0, scaled, est, held))
    lin, states, prep = order.lin, order.states, order.plan
    n = lin.n_states
    if s.branches or s.hysteresis:
        prep.branch_directions = branch_directions(lin, prep.records)
    form, start, diag["initialisation"] = order.taylor or taylor_start(
        s, lin, degs, est, states, prep
    )
    blocks = diag["initialisation"].get("wiener_hammerstein")
    if prep.branch_directions is not None and diag["initialisation"]["chosen"] == CASCADE:
        # the cascade's internal signal is where its static nonlinearity's branch belongs
        v = np.asarray(blocks["internal_signal"])[:, None]
        prep.branch_directions = np.hstack([prep.branch_directions, v])
    only_linear = {"linear": state_form(s, lin, (), ())}
    prep.refined.update(order.refined)  # refined already, when the order was chosen
    if len(degs) > 1:  # if no Taylor candidate beats the linear one: all degrees but the top
        low, low_start, _ = taylor_start(s, lin, degs[:-1], est, states, prep)
        name = f"taylor, degrees {(1, *degs[:-1])}"
        if data_poor(low, prep):  # regularised, as below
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
    if data_poor(form, prep):  # regularised ones too
        w = term_scales(form, prep.records)
        for alpha in RIDGE_GRID:
            candidates[f"taylor, ridge {alpha:g}"] = (form, start, (alpha, w))
    return candidates, prep, lin


def _refined_pick(
    s: Settings, search: OrderSearch, pick: int, n_data: int, scaled: list, est: list,
    held: list, orders: dict[int, Order], diag: dict[str, Any],
) -> int:  # fmt: skip
    """The order search's ``pick`` or the next order, by their refined candidates' held-out
    errors (each refined into ``orders``): the next where it halves the error."""
    orders[pick] = refined_order(s, search, pick, scaled, est, held, False)
    if pick + 1 <= n_data and not out_of_time(f"the quick refinement of {pick + 1} states"):
        # a quick refinement: a halving shows in a round
        orders[pick + 1] = refined_order(s, search, pick + 1, scaled, est, held, True)
    errors = {k: o.errors() for k, o in orders.items()}
    diag["order_refinement"] = {str(k): e for k, e in errors.items()}
    best = {k: min(e.values(), default=np.inf) for k, e in errors.items()}
    if pick + 1 in best and best[pick + 1] < OVERRULE * best[pick]:
        pick += 1
        orders[pick].refined = {}  # refined quickly: the selection refines them in full
    return pick
