"""The model-file document: a versioned JSON envelope around one model's section.

A file is ``{"format", "version", "kind", "taylorid_version", "model",
"diagnostics", "provenance"}`` (``docs/model-format.md``). This module writes
and reads that envelope and gives `Fields`, the field-by-field checker every
section reader uses; the sections themselves are `taylorid.statefile`'s
(kind ``"state"``, a `TaylorModel`) and `taylorid.iofile`'s (kind ``"io"``,
a `TaylorIOModel`). Nothing in a file is ever evaluated: no pickle, no eval.
A file is opened only if it is a regular file of at most `MAX_MODEL_BYTES`,
and a declared basis is checked against `MAX_BASIS_COLUMNS` before anything
is built, so a small hostile file cannot make the reader allocate gigabytes.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..basis._library import MonomialLibrary, n_features
from ..basis._terms import Term, list_term_kinds
from ..exceptions import ModelFileError
from ..utils._validation import MAX_NAME as NAME_LIMIT
from ..utils._validation import check_is_fitted, name_problem
from ._envelope import check_envelope, replaced_in
from ._safe import atomic_write_text, check_readable

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "MAX_BASIS_COLUMNS",
    "MAX_DIMENSION",
    "MAX_MODEL_BYTES",
    "Fields",
    "ModelFileMixin",
    "document_text",
    "jsonable",
    "read_document",
    "terms_json",
    "write_document",
]

FORMAT_NAME = "taylorid-model"
#: Version 2 added ``"kind"``: ``"state"`` (a `TaylorModel`, as in version 1) or
#: ``"io"`` (a `TaylorIOModel`); version-1 files are read as kind ``"state"``. Version 3
#: writes an ``"io"`` model as its parameters and its fitted system (``{"params",
#: "system"}``, `TaylorSystem.to_dict`); versions 1 and 2 still load.
FORMAT_VERSION = 3
MAX_MODEL_BYTES = 256 << 20  # a model file larger than this is refused unread
MAX_BASIS_COLUMNS = 20_000  # columns of one basis a model file may declare
MAX_DIMENSION = 256  # states, inputs, outputs, lags
MAX_NAME = NAME_LIMIT  # characters of one name (the rule names are set with)


def jsonable(v: Any) -> Any:
    """``v`` as plain JSON values: arrays to lists, non-finite floats to strings.

    Keys starting with ``_`` are dropped; anything else becomes its ``repr``.

    Examples
    --------
    >>> jsonable({"a": np.arange(2), "b": float("nan"), "_c": 1})
    {'a': [0, 1], 'b': 'nan'}
    """
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, list | tuple):
        return [jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items() if not str(k).startswith("_")}
    if isinstance(v, np.integer | bool | np.bool_):
        return v.item() if hasattr(v, "item") else v
    if isinstance(v, float | np.floating):
        f = float(v)
        return f if math.isfinite(f) else str(f)  # "inf", "-inf", "nan": strict JSON
    if isinstance(v, int | str) or v is None:
        return v
    return repr(v)


def write_document(
    path: str | Path,
    kind: str,
    section: dict[str, Any],
    diagnostics: dict[str, Any],
    provenance: dict[str, Any] | None = None,
    *,
    inputs: Iterable[str | Path] = (),
) -> None:
    """Write one model's ``section`` as a version-`FORMAT_VERSION` file, atomically.

    ``inputs`` are files the path must not be (the data the model came from).
    """
    text = document_text(kind, section, diagnostics, provenance)
    atomic_write_text(path, text, inputs=inputs)


def document_text(
    kind: str,
    section: dict[str, Any],
    diagnostics: dict[str, Any],
    provenance: dict[str, Any] | None = None,
) -> str:
    """The JSON text of a version-`FORMAT_VERSION` file holding one model's ``section``."""
    from .._version import __version__

    doc = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "kind": kind,
        "taylorid_version": __version__,
        "model": section,
        "diagnostics": diagnostics,
        "provenance": {
            "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            **(provenance or {}),
        },
    }
    replaced = replaced_in(section)
    if replaced:  # a built-in kind this model uses computes the user's function
        doc["replaced"] = replaced
    return json.dumps(jsonable(doc), indent=1, allow_nan=False) + "\n"


def terms_json(lib: MonomialLibrary) -> list[dict[str, Any]]:
    """A built library's extra terms as JSON objects; refuses a plain callable term."""
    labels = lib.get_feature_names()[lib.powers_.shape[0] :]
    out = []
    for label, term in zip(labels, lib.terms_, strict=True):
        if term is None:
            raise ModelFileError(
                f"Cannot save extra term {label!r}: it is a Python callable. Only Term objects "
                f"(kinds {', '.join(list_term_kinds())}) can be saved; for example "
                f"Term('tanh', 1, 0.01)."
            )
        out.append(term.to_dict())
    return out


def _fail(path: Path, why: str) -> ModelFileError:
    return ModelFileError(f"{path.name} is not a usable taylorid model file: {why}")


def read_document(
    path: str | Path, kinds: Sequence[str] = ("state", "io")
) -> tuple[str, dict[str, Any], dict[str, Any]]:
    """The kind, the ``model`` section and the whole document of a model file.

    Checks the envelope (regular file, size, UTF-8 JSON, format, version,
    kind); `Fields` checks the section; `check_envelope` checks ``diagnostics``,
    ``provenance`` and the record of replaced kinds.
    """
    path = check_readable(path, "model file", MAX_MODEL_BYTES)
    try:
        doc = json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise _fail(path, "it is not UTF-8 text.") from None
    except json.JSONDecodeError as exc:
        raise _fail(
            path,
            f"invalid JSON at line {exc.lineno}, column {exc.colno} (truncated or corrupted?).",
        ) from None
    except RecursionError:
        raise _fail(path, "its JSON is nested too deeply.") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT_NAME:
        raise _fail(path, f"the 'format' field is not {FORMAT_NAME!r}.")
    version = doc.get("version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise _fail(path, "the 'version' field is missing or not an integer.")
    if version > FORMAT_VERSION:
        written = doc.get("taylorid_version", "?")
        raise _fail(
            path,
            f"it is format version {version}, written by a newer taylorid "
            f"({str(written)[:20]!r}); this one reads versions up to {FORMAT_VERSION}. "
            f"Upgrade taylorid.",
        )
    if version < 1:
        raise _fail(path, f"unknown format version {version}.")
    kind = doc.get("kind", "state") if version >= 2 else "state"
    if kind not in kinds:
        known = " or ".join(repr(k) for k in kinds)
        raise _fail(path, f"the 'kind' field must be {known}, got {_short(kind)}.")
    if not isinstance(doc.get("model"), dict):
        raise _fail(path, "the 'model' section is missing or not an object.")
    check_envelope(doc, path.name)
    return kind, doc["model"], doc


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


class ModelFileMixin:
    """``to_dict``, ``from_dict``, ``save`` and ``load`` for an estimator.

    The estimator names its ``file_kind`` and two functions: ``section_writer``
    (fitted model -> section) and ``section_reader`` (section, file name ->
    ``{"params": ..., "fitted": {...}}``, checked field by field).
    """

    file_kind = ""
    section_writer: Any = None
    section_reader: Any = None

    def to_dict(self) -> dict[str, Any]:
        """The fitted model as plain JSON values: a model file's ``model`` section."""
        check_is_fitted(self)
        return type(self).section_writer(self)

    @classmethod
    def from_dict(cls, section: Any, where: str = "model") -> Any:
        """A fitted model from a ``model`` section, checked field by field (`to_dict`'s inverse).

        Raises `ModelFileError` naming the first bad field; nothing is evaluated.
        """
        parts = cls.section_reader(section, where)
        model = cls(**parts["params"])
        vars(model).update(parts["fitted"])
        return model

    def save(
        self,
        path: str | Path,
        *,
        provenance: dict[str, Any] | None = None,
        inputs: Iterable[str | Path] = (),
    ) -> None:
        """Write the fitted model to a versioned JSON file, atomically (`write_document`).

        The text is read back by this kind's reader before it is written: a model
        that would not load is refused here (`ModelFileError` naming the field), and
        nothing is written. A failed write leaves an existing file untouched;
        ``inputs`` are files the path must not be (the data the model came from).
        """
        section = self.to_dict()  # type: ignore[attr-defined]
        diagnostics = self.diagnostics_  # type: ignore[attr-defined]
        text = document_text(self.file_kind, section, diagnostics, provenance)
        try:
            type(self).from_dict(json.loads(text)["model"], Path(path).name)
        except ModelFileError as exc:
            raise ModelFileError(f"Not written, it would not read back: {exc}") from None
        atomic_write_text(path, text, inputs=inputs)

    @classmethod
    def load(cls, path: str | Path) -> Any:
        """Read a model file of this kind; every field is validated and nothing is executed."""
        kind, section, doc = read_document(path)
        name = Path(path).name
        if kind != cls.file_kind:
            raise ModelFileError(
                f"{name} holds a model of kind {kind!r}, not {cls.file_kind!r}; "
                f"use taylorid.load_model, which reads every kind."
            )
        model = cls.from_dict(section, name)  # type: ignore[attr-defined]
        model.diagnostics_, model.provenance_ = doc["diagnostics"], doc["provenance"]
        return model


class Fields:
    """Field-by-field checks of one ``model`` section, each refusal naming the field.

    Parameters
    ----------
    section : object
        The parsed ``model`` section (anything: it is checked to be a dict).
    where : str
        The file's name, for messages.
    prefix : str
        The section's path in the document, for messages.

    Examples
    --------
    >>> f = Fields({"n": 3, "xs": [1, 2]}, "m.json")
    >>> f.integer("n", 1, 5), f.array("xs", (2,)).tolist()
    (3, [1.0, 2.0])
    >>> f.array("xs", (3,))
    Traceback (most recent call last):
    ...
    taylorid.exceptions.ModelFileError: m.json: field 'model.xs' has shape (2,); expected (3,).
    """

    def __init__(self, section: Any, where: str, prefix: str = "model") -> None:
        if not isinstance(section, dict):
            raise ModelFileError(f"{where}: the '{prefix}' section is not an object.")
        self.m = section
        self.where = where
        self.prefix = prefix

    def fail(self, key: str, why: str) -> ModelFileError:
        """The error for field ``key``: ``file: field 'model.key' why``."""
        return ModelFileError(f"{self.where}: field '{self.prefix}.{key}' {why}")

    def sub(self, key: str) -> Fields:
        """The checker of the nested object ``key``."""
        v = self.get(key)
        if not isinstance(v, dict):
            raise self.fail(key, "must be an object.")
        return Fields(v, self.where, f"{self.prefix}.{key}")

    def has(self, key: str) -> bool:
        """Whether ``key`` is present and not null."""
        return self.m.get(key) is not None

    def get(self, key: str) -> Any:
        """The raw value of ``key``; refuses a missing field."""
        if key not in self.m:
            raise self.fail(key, "is missing.")
        return self.m[key]

    def choice(self, key: str, options: tuple[str, ...], default: str | None = None) -> str:
        """One of ``options`` (``default`` when absent, if given)."""
        v = self.m.get(key, default) if default is not None else self.get(key)
        if not isinstance(v, str) or v not in options:
            raise self.fail(key, f"must be one of {', '.join(options)}; got {_short(v)}.")
        return v

    def flag(self, key: str) -> bool:
        """A JSON boolean."""
        v = self.get(key)
        if not isinstance(v, bool):
            raise self.fail(key, f"must be true or false; got {_short(v)}.")
        return v

    def integer(self, key: str, lo: int, hi: int) -> int:
        """An integer from ``lo`` to ``hi`` (booleans refused)."""
        v = self.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise self.fail(key, f"must be an integer from {lo} to {hi}; got {_short(v)}.")
        return v

    def number(self, key: str, positive: bool = False) -> float:
        """A finite number (positive, if asked)."""
        v = self.get(key)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.fail(key, f"must be a finite number; got {_short(v)}.")
        if positive and v <= 0:
            raise self.fail(key, f"must be positive; got {v}.")
        return float(v)

    def ints(self, key: str, length: int | None, lo: int, hi: int) -> list[int]:
        """A list of integers from ``lo`` to ``hi`` (of ``length``, if given)."""
        v = self.get(key)
        if not isinstance(v, list) or (length is not None and len(v) != length):
            want = f"a list of {length} integers" if length is not None else "a list of integers"
            raise self.fail(key, f"must be {want}; got {_short(v)}.")
        for i, x in enumerate(v):
            if isinstance(x, bool) or not isinstance(x, int) or not lo <= x <= hi:
                raise self.fail(f"{key}[{i}]", f"must be an integer from {lo} to {hi}.")
        return list(v)

    def names(
        self, key: str, length: int | None = None, *, at_most: int = MAX_DIMENSION
    ) -> list[str]:
        """A list of printable names without control characters or line breaks."""
        v = self.get(key)
        if not isinstance(v, list) or len(v) > at_most or (length is not None and len(v) != length):
            want = f"{length}" if length is not None else f"at most {at_most}"
            raise self.fail(key, f"must be a list of {want} names; got {_short(v)}.")
        for i, s in enumerate(v):
            if name_problem(s):
                raise self.fail(
                    f"{key}[{i}]",
                    f"must be a printable string of 1 to {MAX_NAME} characters, without "
                    f"control characters or line breaks.",
                )
        return list(v)

    def array(self, key: str, shape: Sequence[int], *, finite: bool = True) -> np.ndarray:
        """A float array of exactly ``shape``, finite unless told otherwise."""
        v = self.get(key)
        shape = tuple(shape)
        if _depth(v) != len(shape):
            raise self.fail(key, f"must be a list nested {len(shape)} deep, of shape {shape}.")
        try:
            raw = np.array(v)
            if raw.dtype.kind == "U" and not finite:  # non-finite values are stored as text
                if not np.isin(raw, ["nan", "inf", "-inf"]).all() and raw.size:
                    raise ValueError
            elif raw.dtype.kind not in "iuf" and raw.size:
                raise ValueError
            a = raw.astype(np.float64)
        except (TypeError, ValueError, OverflowError):
            raise self.fail(key, f"must be a (nested) list of numbers of shape {shape}.") from None
        if a.shape != shape:
            raise self.fail(key, f"has shape {a.shape}; expected {shape}.")
        if finite and not np.all(np.isfinite(a)):
            raise self.fail(key, "holds non-finite values (NaN or infinity).")
        return a

    def terms(self, key: str, n_vars: int) -> list[Term]:
        """A list of extra terms of registered kinds over ``n_vars`` variables (may be absent)."""
        raw = self.m.get(key, [])
        if not isinstance(raw, list) or len(raw) > MAX_DIMENSION:
            raise self.fail(key, f"must be a list of at most {MAX_DIMENSION} terms.")
        out = []
        for i, item in enumerate(raw):
            f = Fields(item, self.where, f"{self.prefix}.{key}[{i}]")
            kind = f.choice("kind", tuple(list_term_kinds()))
            var = f.integer("var", 0, n_vars - 1)
            scale = f.number("scale", positive=True) if "scale" in f.m else 1.0
            out.append(Term(kind, var, scale))
        return out

    def basis_budget(self, key: str, n_vars: int, degrees: Sequence[int], bias: bool) -> int:
        """The number of basis columns, refused above `MAX_BASIS_COLUMNS` before any is built."""
        if n_vars > MAX_DIMENSION * MAX_DIMENSION:
            raise self.fail(key, f"declares {n_vars} basis variables; this reader takes fewer.")
        L = n_features(n_vars, tuple(degrees), include_bias=bias)
        if L > MAX_BASIS_COLUMNS:
            raise self.fail(
                key,
                f"with {n_vars} variables declare a basis of {L} columns; this reader takes at "
                f"most {MAX_BASIS_COLUMNS}.",
            )
        return L


def _depth(v: Any) -> int:
    """Nesting depth of lists along the first elements (0 for a scalar)."""
    d = 0
    while isinstance(v, list):
        d += 1
        if not v:
            break
        v = v[0]
    return d
