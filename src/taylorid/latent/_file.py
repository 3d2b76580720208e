"""The model-file section of a `TaylorIOModel` (``"kind": "io"``).

Format 3 writes the estimator's parameters and its fitted system, ``{"params": ...,
"system": system_.to_dict()}``: the one serialiser, whose reader is the one that
`TaylorSystem` runs on itself when it is built, so every model a fit returns reads
back. `io_params` checks the parameters field by field and by the estimator's own
rules. `io_parts` reads the sections of format 2 (the fit's attributes beside the
structure), which still load.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ..basis._terms import Term
from ..dynamics._scaling import Scaling
from ..dynamics._system import TaylorSystem
from ..dynamics._systemdict import read_linear
from ..exceptions import ModelFileError
from ..files._modelfile import MAX_DIMENSION, Fields, jsonable
from ..structures import (
    LaggedStructure,
    StateSpaceStructure,
    read_branches,
    read_hysteresis,
)
from ._lagged import lagged_basis
from ._taylor import state_space_bases

__all__ = ["io_params", "io_parts", "io_section", "read_io_model"]


def read_io_model(cls: Any, section: Any, where: str) -> Any:
    """A fitted ``cls`` (`TaylorIOModel`) from a format-3 or a format-2 ``model`` section."""
    if isinstance(section, dict) and "system" in section:
        r = Fields(section, where)
        params = io_params(r.sub("params"), list(cls._param_names()))
        system = TaylorSystem.from_dict(r.get("system"), where, prefix="model.system")
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FutureWarning)  # an old degrees spelling
                return cls.from_system(system, **params)
        except (ValueError, TypeError) as exc:
            raise ModelFileError(f"{where}: field 'model.params' {exc}") from None
    parts = io_parts(section, where)
    expected = parts.pop("feature_names")
    (ins, outs), sc, form, params = parts["names"], parts["scales"], parts["form"], parts["params"]
    system = TaylorSystem(
        form, parts["theta"], input_names=ins, output_names=outs,
        state_names=form.state_names([f"{nm}~" for nm in outs], [f"{nm}~" for nm in ins]),
        time=params["time"], dt=parts["dt"], linear=parts["linear"],
        scaling=Scaling(sc["u_mean"], sc["u_std"], sc["y_mean"], sc["y_std"]),
        substeps=params["substeps"],
    )  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # an old degrees spelling
        model = cls.from_system(system, **params)
    if list(model.feature_names_) != expected:
        raise ModelFileError(
            f"{where}: field 'model.feature_names' do not match the basis the other "
            f"fields describe."
        )
    model.provenance_ = {}
    return model


def io_section(model: Any) -> dict[str, Any]:
    """The model's section of a format-3 file: its parameters and its system."""
    params = {}
    for k, v in model.get_params(deep=False).items():
        if k == "extra_terms" and v is not None:
            v = [t.to_dict() if isinstance(t, Term) else t for t in v]
        params[k] = jsonable(v)
    return {"params": params, "system": model.system_.to_dict()}


def io_params(r: Fields, names: list[str]) -> dict[str, Any]:
    """The estimator's parameters of a format-3 section, by name: only known names, each a
    JSON number, string, boolean, null or a list of those (``extra_terms``: terms)."""
    out: dict[str, Any] = {}
    for key, v in r.m.items():
        if key == "horizon" and "block_rows" in names and "block_rows" not in r.m:
            key = "block_rows"  # the subspace block rows' name in older files
        if key not in names:
            raise r.fail(
                str(key)[:40], f"is not a parameter of TaylorIOModel ({', '.join(names)})."
            )
        if key == "extra_terms" and v is not None:
            out[key] = r.terms(key, MAX_DIMENSION * MAX_DIMENSION) or None
            continue
        if isinstance(v, list):
            if len(v) > MAX_DIMENSION or not all(
                isinstance(x, int | float | str | bool) for x in v
            ):
                raise r.fail(key, "must be a short list of numbers or names.")
            v = tuple(v)
        elif not (v is None or isinstance(v, int | float | str | bool)):
            raise r.fail(key, "must be a number, a name, true, false or null.")
        if isinstance(v, str) and len(v) > 40:
            raise r.fail(key, "is too long a name for a parameter value.")
        out[key] = v
    return out


def io_parts(section: Any, where: str) -> dict[str, Any]:
    """The checked parts of a format-2 ``model`` section: the structure, its parameters, the
    names, scales and linear model of the system it describes, the estimator's parameters.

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
        if r.has("hysteresis"):
            raise r.fail("hysteresis", "has no place in the lagged form (it is a latent state).")
        theta = form.pack(Theta)
        if r.has("branches"):
            form, theta = read_branches(r, form, theta)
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
        if r.has("branches"):
            form, theta = read_branches(r, form, theta)
        if r.has("hysteresis"):
            form, theta = read_hysteresis(r, form, theta)
    if form.branch_kinds:
        params["branches"] = form.branch_kinds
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
