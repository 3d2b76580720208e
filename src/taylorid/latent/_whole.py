"""A whole `TaylorIOModel` fit around its one fit: the warnings the caller sees, the time
budget, a short record's order chosen among whole fits, the output map and the form.

`TaylorIOModel.fit` hands its records here. One fit runs (`TaylorIOModel._fit_once`);
on a short record, whole fits at other orders follow (`choose_short_order`); where the linear
model explains little of the output, a whole fit with Taylor terms in the output map
competes (`choose_output`); where the state form does not beat its floor, the lagged
form is fitted too (`choose_form`); all under the fit's one time budget
(`time_budget`). The warnings are those of the model returned, re-raised at the
caller's line once the fit is over, and re-raised as well when it fails.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

from ..simulation._record import as_records
from ..utils._progress import progress_to, say
from ..utils._threads import one_blas_thread
from ._budget import say_budget, time_budget
from ._forms import choose_form, tries_lagged
from ._output import choose_output, tries_output
from ._short import choose_short_order, is_short

__all__ = ["fit_whole"]


def fit_whole(
    model: Any, u: Any, y: Any, init_system: Any, args: dict[str, Any], progress: Any
) -> None:
    """Fit ``model`` to ``u``, ``y`` as `TaylorIOModel.fit` does (``args``: its ``dt``,
    ``input_names`` and ``output_names``; ``progress``: its events' callback)."""
    t_start = time.perf_counter()
    caught: list = []
    try:
        with (
            warnings.catch_warnings(record=True) as caught,
            progress_to(progress),
            one_blas_thread(),  # the same model for any number of threads
            time_budget(model.time_budget) as ledger,
        ):
            warnings.simplefilter("always")
            model._fit_once(u, y, init_system=init_system, **args)
            fit = lambda m: m._fit_once(u, y, **args)  # noqa: E731
            weak = tries_output(model, init_system)  # a linear map that explains little
            if is_short(model, init_system):  # a short record's order: among whole fits
                caught[:] = choose_short_order(model, list(caught), fit, t_start)
            if weak:  # the Taylor map's own whole fits, their order ascent too
                internal = lambda m: m._fit_once(u, y, internal=True, **args)  # noqa: E731
                refits = {"internal signal": _whole_fit(internal), "nonlinear": _whole_fit(fit)}
                records = as_records(u, y, args["dt"], input_names=args["input_names"],
                                     output_names=args["output_names"])[0]  # fmt: skip
                caught[:] = choose_output(model, list(caught), refits, t_start, records)
            output_map = model.diagnostics_.get("output_map")  # the lagged fits' own lack it
            if tries_lagged(model, init_system):  # the state form lost to its floor
                caught[:] = choose_form(model, list(caught), fit, t_start)
            if output_map is not None:
                model.diagnostics_["output_map"] = output_map
            say_budget(model.diagnostics_, ledger)
            chosen = model.diagnostics_.get("selection", {}).get("chosen", "the given system")
            say("done", chosen=chosen, seconds=time.perf_counter() - t_start)
    finally:  # the returned model's warnings (or those before an error), at the caller's
        for w in caught:
            warnings.warn(w.message, w.category, stacklevel=3)


def _whole_fit(fit: Any) -> Any:
    """``fit`` followed, on a short record, by its order's choice: a sibling estimator's
    whole fit, which raises the warnings of the model it keeps."""

    def whole(other: Any) -> None:
        with warnings.catch_warnings(record=True) as got:
            warnings.simplefilter("always")
            fit(other)
        kept = list(got)
        if is_short(other, None):
            kept = choose_short_order(other, kept, fit, time.perf_counter())
        for w in kept:
            warnings.warn(w.message, w.category, stacklevel=2)

    return whole
