"""The form is chosen too: the lagged (NARX) form where the state form loses to its floor.

With ``structure="auto"`` (the default) the fit is the state form's. Where that model
does not beat its floor (the mean and the least-squares ARX of `check_floor`, on the
held-out blocks), the state form is the wrong form for the record or its order search
went astray, and an ARX already does better. The lagged form, whose linear candidate
is that ARX refined by simulation error, is then fitted too, at the floor ARX's lags
(chosen on the held-out blocks) and at (2, 2) and (4, 4), and judged by the same held-out
free run. It is returned where it is below `FORM_MARGIN` times the state form's
error: in a near tie the state form stays, with its few states, and a figure does not
flip between the forms with the rounding of a BLAS.

Where the state form beats its floor, the lagged form is not fitted. There it won or
tied on the held-out blocks on every record measured here but one (DaISy 1.2e-4 against
4.3e-4; a 3-state actuator on two seeds; a 400-sample polynomial NARX on one seed): on
that NARX's other seed the lagged form was 14 % lower, and also better on later data
(NRMSE 0.022 against 0.029), a gain this rule leaves. What it saves: on Silverbox the
lagged fit cost 121 s against the state form's 22 s, and its free run diverged on the
arrow's extrapolation, where the state form's is the best published figure.

Every lagged fit's candidates join the selection's table under ``"lagged (na, nb): "``
names; ``diagnostics_["selection"]["forms"]`` gives each form's best held-out error,
``["form"]`` the form chosen and ``["state_chosen"]`` the state form's own winner.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from ._budget import out_of_time
from ._short import detached, fit_sibling, join_fit, take_fit

__all__ = ["FORM_MARGIN", "LAGS", "choose_form", "tries_lagged"]

#: The lagged form is returned where its held-out error is below this share of the state
#: form's: a tenth better, not a tie (the cascaded tanks: 0.045 against 0.089).
FORM_MARGIN = 0.9
#: The lags tried beside the floor ARX's: the short and the lagged form's default.
LAGS = ((2, 2), (4, 4))


def tries_lagged(model: Any, init_system: Any) -> bool:
    """Whether ``model``'s fit (just done) should try the lagged form: the form left to
    the fit, the order too, discrete time, no extra terms (they act on latent states),
    refinement asked for (``max_iter=0`` returns starts, which the forms are not judged
    by), and a state-form model that did not beat its floor."""
    d = model.diagnostics_
    floor = d.get("floor") or {}
    return (
        model.structure == "auto"
        and model.n_states == "auto"
        and model.time == "discrete"
        and not model.extra_terms
        and model.max_iter > 0
        and init_system is None
        and "selection" in d
        and floor.get("beaten") is False
    )


def _lags(model: Any) -> list[tuple[int, int]]:
    arx = (model.diagnostics_.get("floor") or {}).get("arx")
    first = [tuple(int(v) for v in arx["lags"])] if arx else []
    return list(dict.fromkeys([*first, *LAGS]))


def _label(lags: tuple[int, int]) -> str:
    return f"lagged ({lags[0]}, {lags[1]})"


def choose_form(model: Any, caught: list, refit: Callable[[Any], None], t_start: float) -> list:
    """Make ``model`` the better of itself and its lagged-form fits; return its warnings.

    ``refit(other)`` fits another estimator on the same records; ``caught`` are the
    warnings ``model``'s fit raised; ``t_start`` when the fit began.
    """
    state_err = float(model.diagnostics_["held_out_mse"])
    forms: dict[str, float] = {"state": state_err}
    fits: dict[str, tuple[Any, list]] = {}
    for lags in _lags(model):
        label = _label(lags)
        if out_of_time(f"the {label} form"):
            break
        fitted = fit_sibling(model, refit, structure="lagged", lags=lags, hysteresis=False)
        if fitted is None:  # lags the record cannot carry
            continue
        forms[label] = float(fitted[0].diagnostics_["held_out_mse"])
        fits[label] = fitted
    best = min(fits, key=lambda k: forms[k], default=None)
    won = best is not None and forms[best] < FORM_MARGIN * state_err
    state = {k: getattr(model, k) for k in ("diagnostics_", "candidates_")}
    if won:  # the state form's own model stays among the candidates, as a model of its own
        state["candidates_"] = detached(model).candidates_
        take_fit(model, fits[best][0])
        caught = fits[best][1]
    _merge(model, state, fits, forms, best if won else "state")
    model.diagnostics_["fit_seconds"] = time.perf_counter() - t_start
    return caught


def _merge(model: Any, state: dict, fits: dict, forms: dict, chosen: str) -> None:
    """One selection table of both forms in ``model``: the lagged fits' candidates under
    their form's prefix, the state form's under their own names, the forms' errors."""
    diag = model.diagnostics_
    sel = diag["selection"]
    if chosen != "state":  # the lagged fit's own table, prefixed, then the state form's
        prefix = f"{chosen}: "
        sel["chosen"] = prefix + sel["chosen"]
        sel["reason"] = (
            f"the {chosen} form: held-out MSE {forms[chosen]:.4g} against {forms['state']:.4g} "
            f"for the state form, which did not beat its floor; within the form, " + sel["reason"]
        )
        _prefix(sel, diag, model, prefix)
        mine = {k: v for k, v in fits.items() if k != chosen}
        sel["held_out_mse"].update(state["diagnostics_"]["selection"]["held_out_mse"])
        diag["candidates"].update(state["diagnostics_"]["candidates"])
        model.candidates_.update(state["candidates_"])
    else:
        mine = fits
    for label, (other, _) in mine.items():
        join_fit(model, other, f"{label}: ")
    sel["forms"] = forms
    sel["form"] = chosen
    sel["state_chosen"] = state["diagnostics_"]["selection"]["chosen"]  # the state form's best


def _prefix(sel: dict, diag: dict, model: Any, prefix: str) -> None:
    """Rename the winning lagged fit's own entries with its form's prefix."""
    for key in ("held_out_mse", "race", "not_kept"):
        if isinstance(sel.get(key), dict):
            sel[key] = {prefix + k: v for k, v in sel[key].items()}
    sel["bounded"] = [prefix + k for k in sel.get("bounded", [])]
    diag["candidates"] = {prefix + k: v for k, v in diag["candidates"].items()}
    model.candidates_ = {prefix + k: v for k, v in model.candidates_.items()}
