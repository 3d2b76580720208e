"""A `TaylorSystem` as plain JSON values, and back, every field checked: the one serialiser.

`system_to_dict` writes the sampling, the names, the `Scaling`, the structure (its
kind and its own fields, `Structure.to_dict`) and the linear model the initial-state
estimator starts from. `system_from_dict` checks every field with
`taylorid.files.Fields` (type, shape, finiteness, printable names, a basis within
budget before it is built) and refuses with one line naming the field; the structure
is read by the class its kind is registered to. Nothing is evaluated.

`TaylorSystem` runs the same reader on itself when it is built, so a system that
exists can be saved and read back, to the bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..files._modelfile import Fields
from ..simulation._linear import LinearStateSpace
from ..structures import get_structure, structure_kinds
from ._scaling import Scaling

__all__ = ["read_linear", "system_from_dict", "system_to_dict"]

_LINEAR = ("A", "B", "C", "D", "Q", "R", "S")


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
        "scaling": system.scaling.to_dict(),
        "state_scale": None if system.state_scale is None else system.state_scale.tolist(),
        "output_equation": bool(system.output_equation),
        "structure": {"kind": s.kind, **s.to_dict(system.theta)},
    }
    if system.linear is not None:
        d["linear"] = {k: getattr(system.linear, k).tolist() for k in _LINEAR}
    return d


def read_linear(sub: Fields, n: int, m: int, p: int) -> LinearStateSpace:
    """The linear model a file holds (``A`` .. ``S`` of ``n`` states), each shape checked."""
    shapes = {"A": (n, n), "B": (n, m), "C": (p, n), "D": (p, m), "Q": (n, n)}
    shapes.update(R=(p, p), S=(n, p))
    mats = {k: sub.array(k, s) for k, s in shapes.items()}
    return LinearStateSpace(**mats, singular_values=np.ones(n))


def _legacy_kind(r: Fields) -> str:
    """The structure kind of a flat dictionary (``"structure": "state-space"`` or ``"lagged"``
    with its fields beside it), as `TaylorSystem.to_dict` wrote it before kinds."""
    base = r.choice("structure", ("state-space", "lagged"))
    if base == "lagged":
        if r.has("hysteresis"):
            raise r.fail("hysteresis", "has no place in the lagged form (it is a latent state).")
        return "branched-lagged" if r.has("branches") else "lagged"
    if r.has("hysteresis"):
        return "hysteretic"
    return "branched" if r.has("branches") else "state-space"


def system_from_dict(d: Any, where: str = "system", prefix: str = "system") -> dict[str, Any]:
    """The checked arguments of `TaylorSystem` from a dict written by `system_to_dict`."""
    r = Fields(d, where, prefix)
    time = r.choice("time", ("continuous", "discrete"))
    dt = None if r.m.get("dt") is None else r.number("dt", positive=True)
    substeps = r.integer("substeps", 1, 1000)
    ins, outs, states = r.names("input_names"), r.names("output_names"), r.names("state_names")
    m, p, n = len(ins), len(outs), len(states)
    if p < 1 or n < 1:
        raise r.fail("output_names" if p < 1 else "state_names", "must name at least one.")
    flat = isinstance(r.m.get("structure"), str)
    scaling = Scaling.read(r if flat else r.sub("scaling"), m, p)
    state_scale = None if r.m.get("state_scale") is None else r.array("state_scale", (n,))
    if flat:
        kind, sr = _legacy_kind(r), r
    else:
        sr = r.sub("structure")
        kind = sr.choice("kind", tuple(structure_kinds()))
    frame = {"m": m, "p": p, "n": n, "continuous": time == "continuous", "dt": dt,
             "substeps": substeps}  # fmt: skip
    form, theta = get_structure(kind).from_dict(sr, frame)
    if (form.n, form.m, form.p) != (n, m, p):
        raise sr.fail("kind", f"gives {form.n} states, {form.m} inputs, {form.p} outputs; the "
                      f"system names {n}, {m}, {p}.")  # fmt: skip
    linear = None
    if r.has("linear"):
        linear = read_linear(r.sub("linear"), form.linear_states(), m, p)
    return {
        "structure": form,
        "theta": theta,
        "input_names": ins,
        "output_names": outs,
        "state_names": states,
        "time": time,
        "dt": dt,
        "scaling": scaling,
        "state_scale": state_scale,
        "linear": linear,
        "output_equation": r.flag("output_equation"),
        "substeps": substeps,
    }
