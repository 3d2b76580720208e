"""The order of a short record, chosen among whole fits.

On a long record the subspace scores and the refined linear models of two orders
choose the order well. On a short one (hundreds of samples) they do not: the
nonlinear candidates that would show the order need more samples per parameter than
the order search may spend (`data_poor`), so the linear models decide, and they can
share a wrong order. A 3-state oscillating actuator with 500 samples got 2 states
(held-out MSE 0.025, its ARX 0.067); the fit at 3 states reached 0.0029. And a short
record's whole fit costs seconds. So there the fit goes on up the orders: the
selection, all candidates, at the next order, kept while it halves the held-out error
(`OVERRULE`, the rule by which the order search's refined candidates overrule its
choice), at most `MAX_STEPS` orders up, all judged on the same held-out blocks by the
same free run (``diagnostics_["order_ascent"]``). A smaller gain is not taken: a
short record's held-out blocks are a few hundred samples, and on a cascade of tanks
with 1,024 samples an order that lowered them by 44 % simulated later data 30 % worse.

The linear models can also share a wrong order from above: a strongly nonlinear plant's
linear models use extra states to imitate its nonlinearity. A hardening oscillator (two
states, a cubic spring three times the linear one at the largest swings), 1,700 samples:
the subspace search chose 6 states, whose whole fit reached a held-out MSE of 0.048
(later data's NRMSE 0.35); at 2 states the whole fit reached 4e-5 (NRMSE 0.011). So the
fit first scans the orders below (`descend_order`), from one state up, and keeps the
smallest order within `DESCENT_REACH` of the best (the ascent's halving rule, read
downwards) that is no worse than the order chosen. A short record's high orders are its
fragile ones: an overflowing tank's 8-state fit scored 3e-4 on the held-out blocks and
diverged on later data. The scan needs held-out data worth judging by: it runs where the
record holds out two blocks (`judged_on_two_blocks`), not where a tail of a few dozen
samples is all there is. Only where it keeps the order chosen does the ascent run.
"""

from __future__ import annotations

import copy
import time
import warnings
from collections.abc import Callable
from typing import Any

from ._budget import out_of_time
from ._order import ORDER_SAMPLES
from ._settings import OVERRULE
from ._stages import MIN_HELD_BLOCK

__all__ = [
    "DESCENT_REACH",
    "MAX_STEPS",
    "SHORT_RECORD",
    "ascend_order",
    "choose_short_order",
    "descend_order",
    "detached",
    "fit_sibling",
    "is_short",
    "join_fit",
    "judged_on_two_blocks",
    "latent_order",
    "take_fit",
]

#: A record of at most this many estimation samples is short (the DaISy arm's 512, the
#: cascaded tanks' 1,024 are); longer ones keep the order search's choice.
SHORT_RECORD = 2000
#: Orders tried above the order search's choice, at most.
MAX_STEPS = 3
#: The order scan below the order chosen keeps the smallest order whose held-out error is
#: within this factor of the best (the ascent's `OVERRULE`, inverted).
DESCENT_REACH = 1.0 / OVERRULE


def is_short(model: Any, init_system: Any) -> bool:
    """Whether ``model``'s fit (just done) is a short record's with its order to choose."""
    d = model.diagnostics_
    return (
        model.n_states == "auto"
        and model.structure != "lagged"
        and init_system is None
        and d.get("window_sums") == "this process"
        and 0 < int(d.get("start_samples", 0)) <= SHORT_RECORD
        and "selection" in d
    )


def choose_short_order(
    model: Any, caught: list, refit: Callable[[Any], None], t_start: float
) -> list:
    """A short record's order among whole fits: down the orders (`descend_order`), then,
    where no lower order won, up (`ascend_order`); the warnings of the model kept."""
    n = latent_order(model)
    if not judged_on_two_blocks(model):
        return ascend_order(model, caught, refit, t_start)
    caught = descend_order(model, caught, refit, t_start)
    scan = model.diagnostics_["order_descent"]
    if latent_order(model) != n:  # a lower order won: the order above it lost already
        return caught
    caught = ascend_order(model, caught, refit, t_start)
    model.diagnostics_["order_descent"] = scan  # kept where a higher order's fit wins
    return caught


def judged_on_two_blocks(model: Any) -> bool:
    """Whether ``model``'s held-out data are the two blocks of `split_records` (at least
    `MIN_HELD_BLOCK` samples each), not a short record's tail alone: enough to let a lower
    order win without a margin. On 250 samples of a hydraulic actuator (a tail of 50), a
    4-state fit beat the 5 states chosen by five times there, and simulated later data
    five times worse than its own linear model (NRMSE 1.01 against 0.20)."""
    return int(model.diagnostics_.get("held_out_samples", 0)) >= 2 * MIN_HELD_BLOCK


def ascend_order(model: Any, caught: list, refit: Callable[[Any], None], t_start: float) -> list:
    """Make ``model`` the best of itself and whole fits at the orders above it; its warnings.

    ``refit(other)`` fits another estimator on the same records; ``caught`` are the
    warnings ``model``'s fit raised; ``t_start`` when the fit began. The winner's fitted
    attributes go into ``model`` (`take_fit`), with every order's held-out MSE in
    ``diagnostics_["order_ascent"]``; returns the winner's warnings.
    """
    best, best_caught = model, caught
    n = latent_order(model)
    m, p = model.n_inputs_, model.n_outputs_
    samples = int(model.diagnostics_["start_samples"])
    table = {str(n): float(model.diagnostics_["held_out_mse"])}
    for step in range(1, MAX_STEPS + 1):
        k = n + step
        if k * (k + m + p) * ORDER_SAMPLES > samples * p:  # as the order search limits it
            break
        if out_of_time(f"the whole fit at {k} states"):
            break
        fitted = fit_sibling(model, refit, n_states=k)
        if fitted is None:  # an order the data cannot carry
            break
        other, more = fitted
        table[str(k)] = float(other.diagnostics_["held_out_mse"])
        if not table[str(k)] < OVERRULE * best.diagnostics_["held_out_mse"]:
            break
        best, best_caught = other, more
    if best is not model:
        take_fit(model, best)
    model.diagnostics_["order_ascent"] = table
    model.diagnostics_["fit_seconds"] = time.perf_counter() - t_start
    return best_caught


def descend_order(model: Any, caught: list, refit: Callable[[Any], None], t_start: float) -> list:
    """Make ``model`` the smallest order that is as good, among whole fits below it; its
    warnings.

    The orders below ``model``'s are fitted whole from one state up, until one is worse than
    the order before it and more than `DESCENT_REACH` times the best so far (past the best,
    and rising). The order kept is the smallest whose held-out MSE is within
    `DESCENT_REACH` of the best of all, ``model``'s included (the ascent's rule, a higher
    order must halve the error, read downwards), and no worse than ``model``'s: on the
    cascaded tanks, 1 state scored 0.109 against 0.079 for 2 and 0.089 for the 3 chosen, and
    2 are kept. From one state up, the small orders, the cheap fits and the ones a short
    record can carry, come first.
    ``diagnostics_["order_descent"]``: every order's held-out MSE and the one ``chosen``.
    """
    n = latent_order(model)
    fits: dict[int, tuple[Any, list]] = {n: (model, caught)}
    errors = {n: float(model.diagnostics_["held_out_mse"])}
    for k in range(1, n):
        if out_of_time(f"the whole fit at {k} state{'s' if k > 1 else ''}"):
            break
        fitted = fit_sibling(model, refit, n_states=k)
        if fitted is None:
            break
        fits[k] = fitted
        errors[k] = e = float(fitted[0].diagnostics_["held_out_mse"])
        rising = k > 1 and e > errors[k - 1]  # every order below k was fitted
        if rising and e > DESCENT_REACH * min(errors.values()):
            break
    level = min(DESCENT_REACH * min(errors.values()), errors[n])  # n's own error meets it
    chosen = min(k for k, e in errors.items() if e <= level)
    kept, kept_caught = fits[chosen]
    if kept is not model:
        take_fit(model, kept)
    table: dict[str, Any] = {str(k): errors[k] for k in sorted(errors)}
    model.diagnostics_["order_descent"] = {**table, "chosen": chosen}
    model.diagnostics_["fit_seconds"] = time.perf_counter() - t_start
    return kept_caught


def latent_order(model: Any) -> int:
    """A fitted state-form model's order: its states but a hysteresis state (the candidate
    adds one to the order the fit chose)."""
    return int(model.n_states_) - int(bool(getattr(model.form_, "has_hysteresis", False)))


def fit_sibling(model: Any, refit: Callable[[Any], None], **params: Any) -> tuple[Any, list] | None:
    """Another estimator of ``model``'s parameters but ``params``, fitted by ``refit`` on
    the same records, with the warnings its fit raised; None where the data cannot carry
    it (a `ValueError` or an `ArithmeticError`)."""
    other = type(model)(**{**model.get_params(), **params})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            refit(other)
        except (ValueError, ArithmeticError):
            return None
    return other, list(caught)


def take_fit(model: Any, other: Any) -> None:
    """Every fitted attribute of ``other`` (a fit of the same records at another order)
    into ``model``, whose parameters stay as given (``n_states="auto"``)."""
    for key in [k for k in vars(model) if k.endswith("_") or k == "_system"]:
        delattr(model, key)
    for key, value in vars(other).items():
        if key.endswith("_") or key == "_system":
            setattr(model, key, value)
    model.candidates_ = {k: model if v is other else v for k, v in other.candidates_.items()}


def detached(model: Any) -> Any:
    """A copy of fitted ``model`` that is a model of its own (its candidates name it, not
    ``model``), to keep among the candidates once `take_fit` gives ``model`` another fit."""
    kept = copy.copy(model)
    kept.candidates_ = {k: kept if v is model else v for k, v in model.candidates_.items()}
    return kept


def join_fit(model: Any, other: Any, prefix: str) -> None:
    """``other``'s candidates into ``model``'s selection table and ``candidates_``, each
    name under ``prefix``."""
    sel, diag, o = model.diagnostics_["selection"], model.diagnostics_, other.diagnostics_
    sel["held_out_mse"].update({prefix + k: v for k, v in o["selection"]["held_out_mse"].items()})
    diag["candidates"].update({prefix + k: v for k, v in o["candidates"].items()})
    model.candidates_.update({prefix + k: v for k, v in other.candidates_.items()})
