"""The order of a short record, chosen among whole fits.

On a long record the subspace scores and the refined linear models of two orders
choose the order well. On a short one (hundreds of samples) they do not: the
nonlinear candidates that would show the order need more samples per parameter than
the order search may spend (`data_poor`), so the linear models decide, and they can
share a wrong order. A 3-state oscillating actuator with 500 samples got 2 states
(held-out MSE 0.025, its ARX 0.067); the fit at 3 states reached 0.0029. And a short
record's whole fit costs seconds. So there the fit goes on up the orders: the
selection, all candidates, at the next order, kept while it lowers the held-out error
by `ORDER_TOLERANCE` (5 %), at most `MAX_STEPS` orders up, all judged on the same
held-out blocks by the same free run (``diagnostics_["order_ascent"]``).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

from ._order import ORDER_SAMPLES, ORDER_TOLERANCE

__all__ = ["MAX_STEPS", "SHORT_RECORD", "ascend_order", "is_short"]

#: A record of at most this many estimation samples is short (the DaISy arm's 512, the
#: cascaded tanks' 1,024 are); longer ones keep the order search's choice.
SHORT_RECORD = 2000
#: Orders tried above the order search's choice, at most.
MAX_STEPS = 3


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


def ascend_order(
    model: Any, caught: list, refit: Callable[[Any], None]
) -> tuple[Any, list, dict[str, float]]:
    """The best of ``model`` and whole fits at the orders above it, with its warnings.

    ``refit(other)`` fits another estimator on the same records; ``caught`` are the
    warnings ``model``'s fit raised. Returns the winner, its warnings, and every order's
    held-out MSE.
    """
    best, best_caught = model, caught
    n = model.n_states_
    m, p = model.n_inputs_, model.n_outputs_
    samples = int(model.diagnostics_["start_samples"])
    table = {str(n): float(model.diagnostics_["held_out_mse"])}
    for step in range(1, MAX_STEPS + 1):
        k = n + step
        if k * (k + m + p) * ORDER_SAMPLES > samples * p:  # as the order search limits it
            break
        other = type(model)(**{**model.get_params(), "n_states": k})
        with warnings.catch_warnings(record=True) as more:
            warnings.simplefilter("always")
            try:
                refit(other)
            except (ValueError, ArithmeticError):  # an order the data cannot carry
                break
        table[str(k)] = float(other.diagnostics_["held_out_mse"])
        if not table[str(k)] * ORDER_TOLERANCE < best.diagnostics_["held_out_mse"]:
            break
        best, best_caught = other, list(more)
    return best, best_caught, table
