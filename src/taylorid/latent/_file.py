"""The model-file section of a `TaylorIOModel` (format version 2, ``"kind": "io"``).

`io_section` turns a fitted model into plain JSON values; `io_parts` checks
every field (type, shape, finiteness, cross-lengths, printable names) with
`Fields` and refuses with one line naming the field. The basis size implied
by the declared dimensions and degrees is checked against the budget before
any basis is built. Nothing is evaluated: `TaylorIOModel.from_dict` rebuilds
the model from the numbers and names returned here.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..dynamics._structures import LaggedStructure, StateSpaceStructure
from ..dynamics._systemdict import (
    read_branches,
    read_linear,
    read_structure_terms,
    structure_terms_json,
)
from ..files._modelfile import MAX_DIMENSION, Fields, terms_json
from ._init import state_space_bases
from ._lagged import lagged_basis

__all__ = ["io_parts", "io_section"]


def io_section(model: Any) -> dict[str, Any]:
    """The model's section of a version-2 file (plain lists, numbers and strings)."""
    form = model.form_
    d: dict[str, Any] = {
        "structure": model.structure,
        "time": model.time,
        "dt": model.dt_,
        "degrees": [int(v) for v in model.degrees_ if v != 1],  # the Taylor terms' degrees
        "include_bias": bool(model.include_bias),
        "feedthrough": bool(model.feedthrough),
        "nonlinear_output": bool(model.nonlinear_output),
        "substeps": int(model.substeps),
        "n_states": int(model.n_states_),
        "input_names": list(model.input_names_),
        "output_names": list(model.output_names_),
        "u_mean": model.u_mean_.tolist(),
        "u_std": model.u_std_.tolist(),
        "y_mean": model.y_mean_.tolist(),
        "y_std": model.y_std_.tolist(),
        "feature_names": list(model.feature_names_),
    }
    terms = terms_json(form.lib if isinstance(form, LaggedStructure) else form.lib_f)
    if terms:
        d["extra_terms"] = terms
    if isinstance(form, LaggedStructure):
        d["lags"] = [form.na, form.nb]
        d["coef"] = form.unpack(model.theta_).tolist()
        d["free"] = form.free.astype(int).tolist()
        d.update(structure_terms_json(form, model.theta_))
    else:
        F, G = form.unpack(model.theta_)
        lin = model.linear_
        d.update(structure_terms_json(form, model.theta_))
        d.update(
            coef=F.tolist(),
            free=form.free_f.astype(int).tolist(),
            coef_output=G.tolist(),
            free_output=form.free_g.astype(int).tolist(),
            output_feature_names=list(model.output_feature_names_),
            linear={k: getattr(lin, k).tolist() for k in ("A", "B", "C", "D", "Q", "R", "S")},
        )
    return d


def io_parts(section: Any, where: str) -> dict[str, Any]:
    """The checked parts of a file's ``model`` section: `TaylorIOModel.from_parts`' arguments.

    Also ``feature_names``, the names the rebuilt model must give its terms.
    """
    r = Fields(section, where)
    structure = r.choice("structure", ("state", "lagged"))
    time = r.choice("time", ("discrete", "continuous"))
    dt = r.number("dt", positive=True)
    degrees = r.ints("degrees", None, 2, 9)
    if len(set(degrees)) != len(degrees):
        raise r.fail("degrees", f"must not repeat a degree; got {degrees}.")
    bias, feed, nlo = r.flag("include_bias"), r.flag("feedthrough"), r.flag("nonlinear_output")
    substeps = r.integer("substeps", 1, 1000)
    n = r.integer("n_states", 1, MAX_DIMENSION * MAX_DIMENSION)
    in_names, out_names = r.names("input_names"), r.names("output_names")
    m, p = len(in_names), len(out_names)
    if p < 1:
        raise r.fail("output_names", "must name at least one output.")
    scales = {k: r.array(k, (w,)) for k, w in (("u_mean", m), ("u_std", m), ("y_mean", p))}
    scales["y_std"] = r.array("y_std", (p,))
    for k in ("u_std", "y_std"):
        if np.any(scales[k] <= 0):
            raise r.fail(k, "must hold positive scales.")
    degs = (1, *degrees)
    if structure == "lagged":
        na, nb = r.ints("lags", 2, 0, MAX_DIMENSION)
        if na < 1:
            raise r.fail("lags", "must have at least one output lag.")
        if time != "discrete":
            raise r.fail("time", "must be 'discrete' for the lagged structure.")
        n_vars = na * p + nb * m
    else:
        n_vars = n + m
    r.basis_budget("degrees", n_vars, degs, bias)
    terms = r.terms("extra_terms", n_vars)
    params = {
        "extra_terms": terms or None,
        "n_states": n if structure == "state" else "auto",
        "degrees": (1, *degrees),
        "structure": structure,
        "feedthrough": feed,
        "nonlinear_output": nlo,
        "include_bias": bias,
        "time": time,
        "substeps": substeps,
    }
    linear = None
    if structure == "lagged":
        feed_eff = feed and nb > 0
        lib = lagged_basis(n_vars, tuple(degrees), bias, terms)
        L = lib.n_output_features_
        Theta = r.array("coef", (p, L))
        free = _free(r, "free", Theta, required=True)  # the terms FROLS kept
        form = LaggedStructure(na, nb, m, p, lib, Theta, free, feedthrough=feed_eff)
        if form.n != n:
            raise r.fail("n_states", f"is {n}, but lags {[na, nb]} give {form.n}.")
        form, theta = read_branches(r, form, form.pack(Theta))
        params["lags"] = (na, nb)
    else:
        lib_f, lib_g = state_space_bases(n, m, tuple(degrees), bias, terms, feed, nlo)
        F = r.array("coef", (n, lib_f.n_output_features_))
        G = r.array("coef_output", (p, lib_g.n_output_features_))
        q = n - r.has("hysteresis")  # the linear model the hysteresis state extends
        linear = read_linear(r.sub("linear"), q, m, p)
        free_f, free_g = (_free(r, k, M) for k, M in (("free", F), ("free_output", G)))
        form = StateSpaceStructure(
            n, m, p, lib_f, lib_g, F, G, free_f, free_g, continuous=time == "continuous",
            dt=dt, substeps=substeps, feedthrough=feed,
        )  # fmt: skip
        theta = form.pack(F, G)
        form, theta = read_structure_terms(r, form, theta)
    if getattr(form, "kinds", ()):
        params["branches"] = form.kinds
    return {
        "params": params,
        "form": form,
        "theta": theta,
        "dt": dt,
        "names": (in_names, out_names),
        "scales": scales,
        "linear": linear,
        "feature_names": r.names("feature_names", at_most=MAX_DIMENSION**2),
    }


def _free(r: Any, key: str, coef: np.ndarray, required: bool = False) -> np.ndarray:
    """Which entries of ``coef`` are parameters: the file's 0/1 mask ``key`` (the others
    fixed at their value: a pruned term at zero); every entry where a file has none and
    the mask is not ``required`` (a state-space model's file before the masks)."""
    if not (required or r.has(key)):
        return np.ones(coef.shape, dtype=bool)
    free = r.array(key, coef.shape)
    if not np.all((free == 0) | (free == 1)):
        raise r.fail(key, "must hold only 0 and 1.")
    return free.astype(bool)
