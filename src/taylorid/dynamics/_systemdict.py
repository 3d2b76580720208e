"""A `TaylorSystem` as plain JSON values, and back, every field checked.

`system_to_dict` writes the structure (bases by degrees and registered term
kinds, coefficient matrices and their free entries), the sampling, the names,
the scalings and the linear model. `system_from_dict` checks every field with
`taylorid.files.Fields` (type, shape, finiteness, printable names, a basis within
budget before it is built) and refuses with one line naming the field; nothing
is evaluated.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..basis._library import MonomialLibrary
from ..files._modelfile import MAX_DIMENSION, Fields, terms_json
from ._branches import BRANCH_KINDS, add_branches, branch_shape
from ._hysteresis import HystereticStructure, with_hysteresis
from ._linear import LinearStateSpace
from ._structures import LaggedStructure, StateSpaceStructure

__all__ = [
    "branches_json",
    "hysteresis_json",
    "read_branches",
    "read_linear",
    "read_structure_terms",
    "structure_terms_json",
    "system_from_dict",
    "system_to_dict",
]

_LINEAR = ("A", "B", "C", "D", "Q", "R", "S")


def _basis(lib: MonomialLibrary) -> dict[str, Any]:
    return {
        "degrees": [int(d) for d in lib.degrees_],
        "n_vars": int(lib.n_features_in_),
        "terms": terms_json(lib),
    }


def system_to_dict(system: Any) -> dict[str, Any]:
    """The system's fields as plain lists, numbers and strings (`system_from_dict`'s inverse)."""
    s = system.structure
    d: dict[str, Any] = {
        "time": system.time,
        "dt": system.dt,
        "substeps": int(system.substeps),
        "input_names": list(system.input_names),
        "output_names": list(system.output_names),
        "state_names": list(system.state_names),
        "u_offset": system.u_offset.tolist(),
        "u_scale": system.u_scale.tolist(),
        "y_offset": system.y_offset.tolist(),
        "y_scale": system.y_scale.tolist(),
        "state_scale": None if system.state_scale is None else system.state_scale.tolist(),
        "output_equation": bool(system.output_equation),
    }
    if isinstance(s, LaggedStructure):
        d.update(
            structure="lagged",
            lags=[int(s.na), int(s.nb)],
            feedthrough=bool(s.feedthrough),
            basis=_basis(s.lib),
            coef=s.unpack(system.theta).tolist(),
            free=s.free.astype(int).tolist(),
            **structure_terms_json(s, system.theta),
        )
    else:
        F, G = s.unpack(system.theta)
        d.update(structure_terms_json(s, system.theta))
        d.update(
            structure="state-space",
            n_states=int(s.n),
            feedthrough=bool(s.feedthrough),
            basis_f=_basis(s.lib_f),
            basis_g=_basis(s.lib_g),
            coef=F.tolist(),
            free=s.free_f.astype(int).tolist(),
            coef_output=G.tolist(),
            free_output=s.free_g.astype(int).tolist(),
        )
    if system.linear is not None:
        d["linear"] = {k: getattr(system.linear, k).tolist() for k in _LINEAR}
    return d


def branches_json(form: Any, theta: np.ndarray) -> dict[str, Any] | None:
    """A branched structure's branches as JSON values (None for any other structure)."""
    if not getattr(form, "kinds", ()):
        return None
    W, V, b = form.branches(theta)
    return {"kinds": list(form.kinds), "W": W.tolist(), "V": V.tolist(), "b": b.tolist()}


def structure_terms_json(form: Any, theta: np.ndarray) -> dict[str, Any]:
    """The structure terms a file holds beside the Taylor coefficients: ``branches`` and
    ``hysteresis``, each only where ``form`` has them."""
    terms = {"branches": branches_json(form, theta), "hysteresis": hysteresis_json(form, theta)}
    return {k: v for k, v in terms.items() if v is not None}


def hysteresis_json(form: Any, theta: np.ndarray) -> dict[str, Any] | None:
    """A `HystereticStructure`'s hysteresis as JSON values (None for any other structure)."""
    if not isinstance(form, HystereticStructure):
        return None
    c, beta, gamma = form.hysteresis(theta)
    return {"c": c.tolist(), "beta": beta, "gamma": gamma}


def read_structure_terms(r: Fields, form: Any, theta: np.ndarray) -> tuple[Any, np.ndarray]:
    """``form`` and ``theta`` with the file's ``branches`` and ``hysteresis`` (the last
    state; each absent or null for a plain structure), every field checked."""
    form, theta = read_branches(r, form, theta)
    if not r.has("hysteresis"):
        return form, theta
    sub = r.sub("hysteresis")
    n, m = form.n, form.m
    if n < 2:
        raise r.fail("hysteresis", "needs at least one state beside the hysteresis (the last).")
    c = sub.array("c", (n + m,))
    beta, gamma = sub.number("beta"), sub.number("gamma")
    if not beta > abs(gamma):
        raise sub.fail("beta", f"must exceed |gamma| = {abs(gamma):g} (a bounded loop).")
    kinds = getattr(form, "kinds", ())
    branches = form.branches(theta) if kinds else None
    return with_hysteresis(form, theta, c, beta, gamma, kinds, branches)


def read_linear(sub: Fields, n: int, m: int, p: int) -> LinearStateSpace:
    """The linear model a file holds (``A`` .. ``S`` of ``n`` states), each shape checked."""
    shapes = {"A": (n, n), "B": (n, m), "C": (p, n), "D": (p, m), "Q": (n, n)}
    shapes.update(R=(p, p), S=(n, p))
    mats = {k: sub.array(k, s) for k, s in shapes.items()}
    return LinearStateSpace(**mats, singular_values=np.ones(n))


def read_branches(r: Fields, form: Any, theta: np.ndarray) -> tuple[Any, np.ndarray]:
    """``form`` and ``theta`` with the file's ``branches`` (unchanged when it has none),
    every field checked: kinds among `BRANCH_KINDS`, ``W``, ``V``, ``b`` of their shapes.
    A lagged form has no latent state for a hysteresis: that field is refused."""
    if isinstance(form, LaggedStructure) and r.has("hysteresis"):
        raise r.fail("hysteresis", "has no place in the lagged form (it is a latent state).")
    if not r.has("branches"):
        return form, theta
    sub = r.sub("branches")
    kinds = sub.get("kinds")
    if not isinstance(kinds, list) or not 1 <= len(kinds) <= MAX_DIMENSION:
        raise sub.fail("kinds", f"must be a list of 1 to {MAX_DIMENSION} branch kinds.")
    for i, k in enumerate(kinds):
        if not isinstance(k, str) or k not in BRANCH_KINDS:
            raise sub.fail(f"kinds[{i}]", f"must be one of {', '.join(BRANCH_KINDS)}.")
    (rows, over), k = branch_shape(form), len(kinds)
    W, V, b = sub.array("W", (rows, k)), sub.array("V", (over, k)), sub.array("b", (k,))
    return add_branches(form, theta, tuple(kinds), V, W, b)


def _read_basis(r: Fields, key: str) -> MonomialLibrary:
    sub = r.sub(key)
    n_vars = sub.integer("n_vars", 0, MAX_DIMENSION * MAX_DIMENSION)
    degrees = sub.ints("degrees", None, 0, 64)
    if not degrees or len(set(degrees)) != len(degrees):
        raise sub.fail("degrees", f"must list distinct degrees; got {degrees}.")
    sub.basis_budget("degrees", n_vars, degrees, False)
    terms = sub.terms("terms", max(n_vars, 1))
    return MonomialLibrary(tuple(degrees), False, terms or None).build(n_vars)


def _mask(r: Fields, key: str, shape: tuple[int, int]) -> np.ndarray:
    a = r.array(key, shape)
    if not np.all((a == 0) | (a == 1)):
        raise r.fail(key, "must hold only 0 and 1.")
    return a.astype(bool)


def system_from_dict(d: Any, where: str = "system") -> dict[str, Any]:
    """The checked arguments of `TaylorSystem` from a dict written by `system_to_dict`."""
    r = Fields(d, where, "system")
    time = r.choice("time", ("continuous", "discrete"))
    dt = None if r.m.get("dt") is None else r.number("dt", positive=True)
    substeps = r.integer("substeps", 1, 1000)
    ins, outs, states = r.names("input_names"), r.names("output_names"), r.names("state_names")
    m, p, n = len(ins), len(outs), len(states)
    if p < 1 or n < 1:
        raise r.fail("output_names" if p < 1 else "state_names", "must name at least one.")
    scales = {k: r.array(k, (w,)) for k, w in (("u_offset", m), ("u_scale", m))}
    scales.update({k: r.array(k, (p,)) for k in ("y_offset", "y_scale")})
    for k in ("u_scale", "y_scale"):
        if np.any(scales[k] <= 0):
            raise r.fail(k, "must hold positive scales.")
    state_scale = None if r.m.get("state_scale") is None else r.array("state_scale", (n,))
    structure = r.choice("structure", ("state-space", "lagged"))
    feed = r.flag("feedthrough")
    if structure == "lagged":
        na, nb = r.ints("lags", 2, 0, MAX_DIMENSION)
        if na < 1:
            raise r.fail("lags", "must have at least one output lag.")
        feed = feed and nb > 0
        lib = _read_basis(r, "basis")
        L = lib.n_output_features_
        if lib.n_features_in_ != na * p + nb * m:
            raise r.fail("basis", f"does not fit lags {[na, nb]} with {m} inputs, {p} outputs.")
        form: Any = LaggedStructure(
            na, nb, m, p, lib, r.array("coef", (p, L)), _mask(r, "free", (p, L)), feed
        )
        if form.n != n:
            raise r.fail("state_names", f"name {n} states; lags {[na, nb]} give {form.n}.")
        form, theta = read_branches(r, form, form.pack(form.Theta0))
    else:
        if r.integer("n_states", 1, MAX_DIMENSION * MAX_DIMENSION) != n:
            raise r.fail("n_states", f"must equal the {n} state names.")
        lib_f, lib_g = _read_basis(r, "basis_f"), _read_basis(r, "basis_g")
        if lib_f.n_features_in_ != n + m or lib_g.n_features_in_ not in (n, n + m):
            raise r.fail("basis_f", f"must be over {n + m} variables (basis_g over {n} or so).")
        Lf, Lg = lib_f.n_output_features_, lib_g.n_output_features_
        form = StateSpaceStructure(
            n,
            m,
            p,
            lib_f,
            lib_g,
            r.array("coef", (n, Lf)),
            r.array("coef_output", (p, Lg)),
            _mask(r, "free", (n, Lf)),
            _mask(r, "free_output", (p, Lg)),
            continuous=time == "continuous",
            dt=dt or 1.0,
            substeps=substeps,
            feedthrough=feed and lib_g.n_features_in_ == n + m,
        )
        theta = form.pack(form.F0, form.G0)
        form, theta = read_structure_terms(r, form, theta)
    linear = None
    if r.has("linear"):
        q = n - isinstance(form, HystereticStructure)  # the hysteresis extends the linear model
        linear = read_linear(r.sub("linear"), q, m, p)
    return {
        "structure": form,
        "theta": theta,
        "input_names": ins,
        "output_names": outs,
        "state_names": states,
        "time": time,
        "dt": dt,
        "u_offset": scales["u_offset"],
        "u_scale": scales["u_scale"],
        "y_offset": scales["y_offset"],
        "y_scale": scales["y_scale"],
        "state_scale": state_scale,
        "linear": linear,
        "output_equation": r.flag("output_equation"),
        "substeps": substeps,
    }
