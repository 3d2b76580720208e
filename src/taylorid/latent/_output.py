"""The output map is chosen too: Taylor terms in ``g`` where a linear one explains little.

The state form's output map is linear by default, ``y = C x + D u``: an output can be a
state coordinate, so Taylor terms in ``g`` add parameters that extrapolate worse. That
fails where the output is an even function of the states: a pulse counter on a pulley
that turns both ways (a direction-blind speed sensor), a rectifier, a square-law
detector. There the best linear approximation of the record is near zero, so its linear
model, the states the Taylor terms start from, and the least-squares ARX all explain
little more than the mean, and every candidate inherits that. Measured on a drive whose
pulley speed is read without its sign (500 samples, the class test, seeds 1 to 6): one
state, later data's NRMSE 0.91 to 1.09, no better than the mean.

With ``nonlinear_output="auto"`` (the default) the fit is made again, with Taylor terms
in ``g`` and its linear part read from the output's internal signal
(`taylorid.latent._internal`; from the usual linear model where that does not apply),
where the best linear model of the held-out blocks, the refined linear candidate or the
floor's ARX, leaves more than `WEAK_LINEAR` of the mean's error (on the six benchmarks
here the ARX alone leaves 0.1 % to 18 %). That fit, with its own order ascent on a
short record, is returned where its held-out error is below `FORM_MARGIN` times the
linear map's and its free run over the whole records is better too (`record_mse`): on
the drive's six seeds it was, and its later data's NRMSE is 0.09 to 0.60.
``diagnostics_["output_map"]`` gives the errors and the map chosen; the other fit's
candidates join the selection's table under ``"linear output: "`` or
``"internal signal: "`` names.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ._budget import out_of_time
from ._forms import FORM_MARGIN
from ._plan import protocol_window
from ._short import detached, fit_sibling, join_fit, take_fit

__all__ = ["WEAK_LINEAR", "choose_output", "tries_output"]

#: The linear map is weak where its best linear model's held-out MSE is above this share
#: of the mean's (explains less than half of the output's held-out variance).
WEAK_LINEAR = 0.5


def tries_output(model: Any, init_system: Any) -> bool:
    """Whether ``model``'s fit (just done) should try Taylor terms in its output map: the
    map left to the fit, the state form, degrees above one, refinement asked for, and a
    linear model that explains less than half of the mean's held-out error."""
    d = model.diagnostics_
    floor = d.get("floor") or {}
    if not (
        isinstance(model.nonlinear_output, str)
        and model.structure != "lagged"
        and max(model.degrees) > 1
        and model.max_iter > 0
        and init_system is None
        and "selection" in d
        and floor.get("mean")
    ):
        return False
    arx = (floor.get("arx") or {}).get("held_out_mse", float("inf"))
    linear = d["selection"]["held_out_mse"].get("linear", float("inf"))
    return min(float(arx), float(linear)) > WEAK_LINEAR * float(floor["mean"])


def record_mse(model: Any, records: list) -> float:
    """``model``'s free run over every whole record after its init window, started as a
    user starts it (``predict(init_window=...)``): the MSE of outputs scaled to unit
    deviation. A short record's held-out blocks are a few dozen samples, where an output
    even in the states may keep one sign: the whole record shows a model that fits them
    and not the rest."""
    errs = []
    for rec in records:
        w = max(protocol_window(rec.n_samples), model.n_states_)
        sim = model.predict(rec.u, rec.y, init_window=w)
        errs.append(np.mean(((sim[w:] - rec.y[w:]) / model.y_std_) ** 2))
    e = float(np.mean(errs))
    return e if np.isfinite(e) else np.inf


def choose_output(model: Any, caught: list, refits: dict[str, Callable[[Any], None]],
                  t_start: float, records: list) -> list:  # fmt: skip
    """Make ``model`` the better of itself and its fit with Taylor terms in ``g``; return
    its warnings. ``refits`` are that fit by the start it takes, the first that applies
    is made (``"internal signal"``: `taylorid.latent._internal`, one input or two and one
    output; ``"nonlinear"``: the linear model of ``u`` to ``y``); ``caught`` and
    ``t_start`` as in `choose_form`; ``records`` the estimation records (`record_mse`).
    It is returned where a tenth better on the held-out blocks and better on the whole
    records too."""
    errors = {"linear": float(model.diagnostics_["held_out_mse"])}
    whole = {"linear": record_mse(model, records)}
    fits: dict[str, tuple[Any, list]] = {}
    for label, refit in refits.items():
        if out_of_time(f"the output map's {label} fit"):
            break
        fitted = fit_sibling(model, refit, nonlinear_output=True)
        if fitted is not None:  # None: the start does not apply, or the data cannot carry it
            errors[label] = float(fitted[0].diagnostics_["held_out_mse"])
            whole[label] = record_mse(fitted[0], records)
            fits[label] = fitted
            break
    best = next(iter(fits), None)
    won = (
        best is not None
        and errors[best] < FORM_MARGIN * errors["linear"]
        and whole[best] < whole["linear"]
    )
    if won:  # the linear map's model stays among the candidates, as a model of its own
        kept = detached(model)
        take_fit(model, fits[best][0])
        caught = fits[best][1]
        join_fit(model, kept, "linear output: ")
    elif best is not None:
        join_fit(model, fits[best][0], f"{best}: ")
    model.diagnostics_["output_map"] = {
        "held_out_mse": errors,
        "record_mse": whole,
        "chosen": best if won else "linear",
        "reason": (
            f"the linear model explains little: its held-out MSE is more than {WEAK_LINEAR:g} "
            "times the mean's"
        ),
    }
    model.diagnostics_["fit_seconds"] = time.perf_counter() - t_start
    return caught
