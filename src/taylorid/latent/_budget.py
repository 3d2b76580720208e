"""A fit's time budget: where the selection checks it, and what it skipped.

``TaylorIOModel(time_budget=seconds)`` bounds the work a fit may do without: the
steps after the subspace start, in the order the selection takes them. Before each
such step the fit asks `out_of_time`; once the budget is spent, the step is skipped
and named, and the fit returns the best model it has, judged as always on the held-out
blocks. The steps, in the order they come:

1. the quick refinement of the order above the one chosen (the order search);
2. each optimiser round of each candidate's stages (the first candidate, the linear
   model, is always scored, from its start if no round is left);
3. every candidate after the first: the Taylor model, the lower degrees, the branched
   and the hysteretic ones;
4. pruning the winner;
5. the standard errors (`parameter_uncertainty`);
6. a short record's whole fits at other orders (`choose_short_order`): lower, then
   higher;
7. the output map's Taylor terms, where the linear map explains little (`choose_output`);
8. the lagged form, where the state form lost to its floor (`choose_form`).

So the budget goes first to what wins most often: the linear and Taylor models
before their extensions, the refinement before the pruning. A round or a step that
has begun is finished, so a fit ends within one round of its budget, plus the parts
it cannot do without (the start, the floor and each candidate's held-out judgement).
What was skipped is in ``diagnostics_["time_budget"]``, and the fit warns
(`BudgetWarning`). Without a budget (the default) nothing is checked or recorded.

Examples
--------
>>> with time_budget(None) as ledger:
...     out_of_time("pruning")
False
>>> ledger is None
True
>>> with time_budget(1e-9) as ledger:  # spent at the first check
...     out_of_time("pruning")
True
>>> ledger.report()["skipped"]
['pruning']
"""

from __future__ import annotations

import contextvars
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from ..exceptions import BudgetWarning
from ..utils._progress import say

__all__ = ["Ledger", "clock", "out_of_time", "say_budget", "time_budget"]

#: The clock the budget reads (a test may replace it).
clock = time.perf_counter

_LEDGER: contextvars.ContextVar[Ledger | None] = contextvars.ContextVar("ledger", default=None)


class Ledger:
    """The budget of one fit: its seconds, when it began, and the steps it skipped."""

    def __init__(self, seconds: float) -> None:
        self.seconds = float(seconds)
        self.start = clock()
        self.skipped: list[str] = []

    def elapsed(self) -> float:
        """Seconds since the fit began."""
        return clock() - self.start

    def report(self) -> dict[str, Any]:
        """What ``diagnostics_["time_budget"]`` holds: the budget, the time, the skips."""
        return {"seconds": self.seconds, "elapsed": self.elapsed(), "skipped": list(self.skipped)}


@contextmanager
def time_budget(seconds: float | None) -> Iterator[Ledger | None]:
    """Run a fit under a budget of ``seconds`` (None: no budget; the ledger is None).

    A fit inside another's budget (a short record's fits at higher orders) shares it. A
    value that is not a positive number gives no ledger: the fit's own check of its
    parameters (`check_settings`) refuses it, in its words.
    """
    outer = _LEDGER.get()
    usable = isinstance(seconds, int | float) and not isinstance(seconds, bool) and seconds > 0
    ledger = outer if outer is not None or not usable else Ledger(float(seconds))
    token = _LEDGER.set(ledger)
    try:
        yield ledger
    finally:
        _LEDGER.reset(token)


def out_of_time(step: str) -> bool:
    """Whether the budget is spent; if so, ``step`` is recorded as skipped (and said)."""
    ledger = _LEDGER.get()
    if ledger is None or ledger.elapsed() < ledger.seconds:
        return False
    if step not in ledger.skipped:
        ledger.skipped.append(step)
        say("skipped", step=step, budget=ledger.seconds)
    return True


def say_budget(diag: dict[str, Any], ledger: Ledger | None) -> None:
    """Record a fit's budget in ``diag["time_budget"]``; warn when it skipped a step."""
    if ledger is None:
        return
    diag["time_budget"] = info = ledger.report()
    if info["skipped"]:
        steps = info["skipped"]
        shown = "; ".join(steps[:6]) + (f"; and {len(steps) - 6} more" if len(steps) > 6 else "")
        warnings.warn(
            f"The time budget of {info['seconds']:g} s was spent after {info['elapsed']:.1f} s; "
            f"skipped: {shown}. The model is the best of what was fitted "
            "(diagnostics_['time_budget']); a larger time_budget (--time-budget) fits the rest.",
            BudgetWarning,
            stacklevel=3,
        )
