"""The model-file section of a `TaylorModel` (kind ``"state"``; every version-1 file).

`state_section` turns a fitted model into plain JSON values; `state_parts`
checks every field with `Fields` (type, shape, finiteness, cross-lengths,
printable names, a registered term kind) and refuses with one line naming
the field. The basis size implied by the names and degrees is checked
against the budget before the basis is built. `TaylorModel.from_dict`
assembles the model from what is returned here; nothing is evaluated.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..basis._library import MAX_DEGREE, MonomialLibrary
from ..differentiation._estimators import get_differentiator
from ..files._modelfile import Fields, jsonable, terms_json

__all__ = ["state_parts", "state_section"]


_FORMULATIONS = ("derivative", "integral", "discrete")


def state_section(model: Any) -> dict[str, Any]:
    """The ``model`` section of a fitted `TaylorModel`.

    Refuses models whose extra terms are Python callables (they cannot be
    stored without code).
    """
    lib = model.library_
    terms = terms_json(lib)
    diff = model.differentiation_
    solver = model.solver_
    params = solver.get_params(deep=False) if hasattr(solver, "get_params") else {}
    return {
        "time": model.time,
        "formulation": model.formulation,
        "degrees": list(lib.degrees_),
        "extra_terms": terms,
        "state_names": model.state_names_,
        "input_names": model.input_names_,
        "output_names": model.output_names_,
        "support": model.support_.astype(int).tolist(),
        "powers": model.powers_.tolist(),
        "feature_names": model.feature_names_,
        "coef": model.coef_,
        "coef_output": model.coef_output_,
        "coef_stderr": model.coef_stderr_,
        "coef_output_stderr": model.coef_output_stderr_,
        "column_rms": model.column_rms_,
        "target_rms": model.target_rms_,
        "state_scale": model.state_scale_,
        "differentiation": None if diff is None else getattr(diff, "registry_name", None),
        "solver": {
            "name": getattr(solver, "name", type(solver).__name__),
            "params": jsonable(params),
        },
    }


def state_parts(section: Any, where: str) -> dict[str, Any]:
    """The checked parts of a ``model`` section, for `TaylorModel.from_dict`.

    ``params`` (the constructor's) and ``fitted`` (the fitted attributes, by name).
    """
    r = Fields(section, where)
    time = r.choice("time", ("continuous", "discrete"))
    formulation = r.choice("formulation", _FORMULATIONS, default="derivative")
    degrees = r.ints("degrees", None, 0, MAX_DEGREE)
    if not degrees or len(set(degrees)) != len(degrees):
        raise r.fail("degrees", f"must list distinct degrees; got {degrees}.")
    states = r.names("state_names")
    inputs = r.names("input_names")
    outputs = r.names("output_names")
    n, k_in, q = len(states), len(inputs), len(outputs)
    if n < 1:
        raise r.fail("state_names", "must name at least one state.")
    terms = r.terms("extra_terms", n + k_in)
    L_all = r.basis_budget("degrees", n + k_in, degrees, False) + len(terms)
    lib = MonomialLibrary(tuple(degrees), False, terms or None).build(n + k_in)
    support = r.ints("support", L_all, 0, 1)
    keep = np.asarray(support, dtype=bool)
    L = int(keep.sum())
    feats = [nm for nm, s in zip(lib.get_feature_names(states + inputs), keep, strict=True) if s]
    if r.names("feature_names", L, at_most=L_all) != feats:
        raise r.fail("feature_names", "do not match the basis the other fields describe.")
    powers = lib.powers_[keep[: lib.powers_.shape[0]]]
    stored = r.array("powers", powers.shape, finite=True) if powers.size else np.zeros((0,))
    if powers.size and not np.array_equal(stored, powers):
        raise r.fail("powers", "do not match the basis the other fields describe.")

    def optional(key: str, shape: tuple[int, ...], default: np.ndarray | None) -> Any:
        return r.array(key, shape) if r.has(key) else default

    def stderr(key: str, shape: tuple[int, ...]) -> Any:  # NaN where not estimable
        return r.array(key, shape, finite=False) if r.has(key) else None

    coef = r.array("coef", (n, L))
    if q:
        coef_out = r.array("coef_output", (q, L))
    elif r.has("coef_output"):
        raise r.fail("coef_output", "must be null for a model without outputs.")
    else:
        coef_out = None
    column_rms = optional("column_rms", (L,), np.ones(L))
    target_rms = optional("target_rms", (n + q,), np.ones(n + q))
    state_scale = optional("state_scale", (n,), np.ones(n))
    for key, v in (("column_rms", column_rms), ("target_rms", target_rms)):
        if np.any(v < 0):
            raise r.fail(key, "must hold non-negative values.")
    diff = r.m.get("differentiation")
    if diff is not None and not isinstance(diff, str):
        raise r.fail("differentiation", f"must be a name or null; got {diff!r:.40}.")
    fitted = {
        "state_names_": states,
        "input_names_": inputs,
        "output_names_": outputs,
        "n_states_": n,
        "n_inputs_": k_in,
        "n_outputs_": q,
        "n_features_in_": n + k_in,
        "library_": lib,
        "support_": keep,
        "powers_": powers,
        "feature_names_": feats,
        "coef_": coef,
        "coef_output_": coef_out,
        "coef_stderr_": stderr("coef_stderr", (n, L)),
        "coef_output_stderr_": stderr("coef_output_stderr", (q, L)) if q else None,
        "column_rms_": column_rms,
        "target_rms_": target_rms,
        "state_scale_": state_scale,
        "solver_": None,
        "diagnostics_": {},
        "provenance_": {},
    }
    params = {
        "degrees": tuple(degrees),
        "extra_terms": terms or None,
        "time": time,
        "formulation": formulation,
    }
    try:
        fitted["differentiation_"] = get_differentiator(diff)
    except ValueError:
        raise r.fail("differentiation", f"names no known estimator: {str(diff)[:40]!r}.") from None
    return {"params": params, "fitted": fitted}
