"""The model-file section of a `TaylorIOModel` (format version 2, ``"kind": "io"``).

`to_dict` turns a fitted model into plain JSON values; `from_dict` checks
every field (type, shape, finiteness, cross-lengths, printable names) and
refuses with one line naming the field, before anything is built: the basis
size implied by the declared dimensions and degrees is checked against a
budget first, so a small hostile file cannot make the reader allocate
gigabytes. Nothing is evaluated; the model is rebuilt from numbers and names.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .basis import MonomialLibrary, n_features
from .exceptions import ModelFileError
from .forms import LaggedForm, StateSpaceForm
from .iomodel import TaylorIOModel
from .subspace import LinearStateSpace

__all__ = ["MAX_BASIS_COLUMNS", "from_dict", "to_dict"]

MAX_BASIS_COLUMNS = 20_000  # columns of one basis a model file may declare
MAX_DIMENSION = 256  # states, inputs, outputs, lags


def to_dict(model: Any) -> dict[str, Any]:
    """The model's section of a version-2 file (plain lists, numbers and strings)."""
    form = model.form_
    d: dict[str, Any] = {
        "structure": model.structure,
        "time": model.time,
        "dt": model.dt_,
        "degrees": [int(v) for v in model.degrees_],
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
    if isinstance(form, LaggedForm):
        d["lags"] = [form.na, form.nb]
        d["coef"] = form.unpack(model.theta_).tolist()
        d["free"] = form.free.astype(int).tolist()
    else:
        F, G = form.unpack(model.theta_)
        lin = model.linear_
        d.update(
            coef=F.tolist(),
            coef_output=G.tolist(),
            output_feature_names=list(model.output_feature_names_),
            linear={k: getattr(lin, k).tolist() for k in ("A", "B", "C", "D", "Q", "R", "S")},
        )
    return d


class _Reader:
    """Field-by-field checks of one ``model`` section, each refusal naming the field."""

    def __init__(self, section: Any, where: str) -> None:
        if not isinstance(section, dict):
            raise ModelFileError(f"{where}: the 'model' section is not an object.")
        self.m = section
        self.where = where

    def fail(self, key: str, why: str) -> ModelFileError:
        return ModelFileError(f"{self.where}: field 'model.{key}' {why}")

    def get(self, key: str) -> Any:
        if key not in self.m:
            raise self.fail(key, "is missing.")
        return self.m[key]

    def choice(self, key: str, options: tuple[str, ...]) -> str:
        v = self.get(key)
        if v not in options:
            raise self.fail(key, f"must be one of {', '.join(options)}; got {_short(v)}.")
        return v

    def flag(self, key: str) -> bool:
        v = self.get(key)
        if not isinstance(v, bool):
            raise self.fail(key, f"must be true or false; got {_short(v)}.")
        return v

    def integer(self, key: str, lo: int, hi: int) -> int:
        v = self.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise self.fail(key, f"must be an integer from {lo} to {hi}; got {_short(v)}.")
        return v

    def number(self, key: str, positive: bool = False) -> float:
        v = self.get(key)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.fail(key, f"must be a finite number; got {_short(v)}.")
        if positive and v <= 0:
            raise self.fail(key, f"must be positive; got {v}.")
        return float(v)

    def ints(self, key: str, length: int | None, lo: int, hi: int) -> list[int]:
        v = self.get(key)
        if not isinstance(v, list) or (length is not None and len(v) != length):
            want = f"a list of {length} integers" if length is not None else "a list of integers"
            raise self.fail(key, f"must be {want}; got {_short(v)}.")
        for i, x in enumerate(v):
            if isinstance(x, bool) or not isinstance(x, int) or not lo <= x <= hi:
                raise self.fail(f"{key}[{i}]", f"must be an integer from {lo} to {hi}.")
        return v

    def names(self, key: str, length: int) -> list[str]:
        v = self.get(key)
        if not isinstance(v, list) or len(v) != length:
            raise self.fail(key, f"must be a list of {length} names; got {_short(v)}.")
        for i, s in enumerate(v):
            if not isinstance(s, str) or not s or len(s) > 200 or not s.isprintable():
                raise self.fail(
                    f"{key}[{i}]",
                    "must be a printable string of 1 to 200 characters, without control "
                    "characters or line breaks.",
                )
        return v

    def array(self, key: str, shape: tuple[int, ...], *, psd: bool = False) -> np.ndarray:
        v = self.get(key)
        try:
            a = np.array(v, dtype=np.float64)
        except (TypeError, ValueError):
            raise self.fail(key, "must be a (nested) list of numbers.") from None
        if a.shape != shape:
            raise self.fail(key, f"has shape {a.shape}; expected {shape}.")
        if not np.all(np.isfinite(a)):
            raise self.fail(key, "holds non-finite values (NaN or infinity).")
        return a


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def from_dict(section: Any, where: str) -> Any:
    """A fitted `TaylorIOModel` from a file's ``model`` section, checked field by field."""
    r = _Reader(section, where)
    structure = r.choice("structure", ("state", "lagged"))
    time = r.choice("time", ("discrete", "continuous"))
    dt = r.number("dt", positive=True)
    degrees = r.ints("degrees", None, 2, 9)
    if len(set(degrees)) != len(degrees):
        raise r.fail("degrees", f"must not repeat a degree; got {degrees}.")
    bias, feed, nlo = r.flag("include_bias"), r.flag("feedthrough"), r.flag("nonlinear_output")
    substeps = r.integer("substeps", 1, 1000)
    n = r.integer("n_states", 1, MAX_DIMENSION * MAX_DIMENSION)
    m = len(r.get("input_names")) if isinstance(r.get("input_names"), list) else -1
    p = len(r.get("output_names")) if isinstance(r.get("output_names"), list) else -1
    if not 0 <= m <= MAX_DIMENSION:
        raise r.fail("input_names", f"must be a list of at most {MAX_DIMENSION} names.")
    if not 1 <= p <= MAX_DIMENSION:
        raise r.fail("output_names", f"must be a list of 1 to {MAX_DIMENSION} names.")
    in_names, out_names = r.names("input_names", m), r.names("output_names", p)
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
    _budget(r, n_vars, degs, bias)
    params = {
        "n_states": n if structure == "state" else "auto",
        "degrees": tuple(degrees),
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
        lib = MonomialLibrary(degs, bias).build(n_vars)
        L = lib.n_output_features_
        Theta = r.array("coef", (p, L))
        free = r.array("free", (p, L))
        if not np.all((free == 0) | (free == 1)):
            raise r.fail("free", "must hold only 0 and 1.")
        form = LaggedForm(na, nb, m, p, lib, Theta, free.astype(bool), feedthrough=feed_eff)
        if form.n != n:
            raise r.fail("n_states", f"is {n}, but lags {[na, nb]} give {form.n}.")
        theta = form.pack(Theta)
        params["lags"] = (na, nb)
    else:
        lib_f = MonomialLibrary(degs, bias).build(n + m)
        lib_g = MonomialLibrary(degs if nlo else (1,), bias).build(n + (m if feed else 0))
        F = r.array("coef", (n, lib_f.n_output_features_))
        G = r.array("coef_output", (p, lib_g.n_output_features_))
        lin = r.get("linear")
        if not isinstance(lin, dict):
            raise r.fail("linear", "must be an object with A, B, C, D, Q, R, S.")
        sub = _Reader(lin, where)
        shapes = {"A": (n, n), "B": (n, m), "C": (p, n), "D": (p, m), "Q": (n, n)}
        shapes.update(R=(p, p), S=(n, p))
        mats = {k: sub.array(k, s) for k, s in shapes.items()}
        linear = LinearStateSpace(**mats, singular_values=np.ones(n))
        form = StateSpaceForm(
            n,
            m,
            p,
            lib_f,
            lib_g,
            F,
            G,
            np.ones_like(F, bool),
            np.ones_like(G, bool),
            continuous=time == "continuous",
            dt=dt,
            substeps=substeps,
            feedthrough=feed,
        )
        theta = form.pack(F, G)
    model = TaylorIOModel.from_parts(
        params, form, theta, dt=dt, names=(in_names, out_names), scales=scales, linear=linear
    )
    if list(model.feature_names_) != r.get("feature_names"):
        raise r.fail("feature_names", "do not match the basis the other fields describe.")
    return model


def _budget(r: _Reader, n_vars: int, degs: tuple[int, ...], bias: bool) -> None:
    """Refuse a declared basis larger than ``MAX_BASIS_COLUMNS`` before building it."""
    if n_vars > MAX_DIMENSION * MAX_DIMENSION:
        raise r.fail("n_states", f"declares {n_vars} basis variables, more than this reader takes.")
    L = n_features(n_vars, degs, include_bias=bias)
    if L > MAX_BASIS_COLUMNS:
        raise r.fail(
            "degrees",
            f"with {n_vars} variables declare a basis of {L} columns; this reader takes at "
            f"most {MAX_BASIS_COLUMNS}.",
        )
