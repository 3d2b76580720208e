"""`save_model` and `load_model`: model files of any registered kind, by the file's ``"kind"``.

Each estimator registers its kind (`register_model_kind`): ``"state"`` is
`TaylorModel`'s, ``"io"`` `TaylorIOModel`'s. It writes and reads its own section
(``to_dict`` / ``from_dict``) inside the envelope of `taylorid.files`; this module
knows no estimator by name.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..exceptions import ModelFileError
from ..utils._registry import Registry
from ..utils._validation import check_is_fitted
from ._modelfile import read_document

__all__ = ["load_model", "model_kinds", "register_model_kind", "save_model"]


def _check_model_kind(kind: str, cls: Any) -> None:
    """The model-kind protocol: a class declaring ``file_kind``, with ``to_dict``, ``save``
    and a ``from_dict(section, where)`` classmethod (as `ModelFileMixin` gives)."""
    if not isinstance(cls, type):
        raise TypeError(f"register_model_kind({kind!r}, ...) takes a class, got {cls!r}.")
    if getattr(cls, "file_kind", None) != kind:
        declared = getattr(cls, "file_kind", None)
        raise ValueError(f"{cls!r} declares file_kind {declared!r}, not {kind!r}.")
    missing = [m for m in ("from_dict", "to_dict", "save") if not callable(getattr(cls, m, None))]
    if missing:
        raise TypeError(
            f"{cls.__name__} cannot read and write model files: it lacks {', '.join(missing)} "
            f"(taylorid.files.ModelFileMixin gives them)."
        )
    try:
        inspect.signature(cls.from_dict).bind({}, "model")
    except TypeError:
        raise TypeError(
            f"{cls.__name__}.from_dict must take (section, where) as a classmethod."
        ) from None


_KINDS: Registry[type] = Registry("model kind", check=_check_model_kind)


def register_model_kind(kind: str, cls: type, *, replace: bool = False) -> type:
    """Register the estimator class that writes and reads model files of ``kind``.

    The class has ``file_kind == kind``, ``save``, ``to_dict`` and ``from_dict`` (as
    `taylorid.files.ModelFileMixin` gives), checked here. The built-in kinds
    (``"state"``, ``"io"``) are replaced only with ``replace=True``.
    """
    return _KINDS.add(kind, cls, replace=replace)


def builtin_model_kind(kind: str, cls: type) -> type:
    """Register one of the package's own estimators (`register_model_kind` refuses to
    replace it by accident)."""
    return _KINDS.add(kind, cls, builtin=True)


def model_kinds() -> dict[str, type]:
    """The registered model kinds and their estimator classes."""
    return dict(_KINDS)


def save_model(
    model: Any,
    path: str | Path,
    *,
    provenance: dict[str, Any] | None = None,
    inputs: Sequence[str | Path] = (),
) -> None:
    """Write a fitted `TaylorModel` or `TaylorIOModel` to ``path`` as versioned JSON, atomically.

    A failed write leaves an existing file untouched. ``inputs`` are files the
    path must not be (the data the model came from). Refuses models whose
    extra terms are Python callables (they cannot be stored without code).

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np
    >>> from taylorid import TaylorModel
    >>> x = np.linspace(0.1, 1, 50)[:, None]
    >>> m = TaylorModel(degrees=(1,)).fit(x, x_dot=-2 * x)
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "m.json"
    >>> save_model(m, p)
    >>> load_model(p).coef_.round(6).tolist()
    [[-2.0]]
    """
    check_is_fitted(model)
    if not isinstance(model, tuple(_KINDS.values())):
        raise TypeError(f"save_model takes a TaylorModel or TaylorIOModel, not {type(model)}.")
    model.save(path, provenance=provenance, inputs=inputs)


def load_model(path: str | Path) -> Any:
    """Read a model file written by `save_model`; validate it; return the fitted model.

    A `TaylorModel` for kind ``"state"`` (and every version-1 file), a
    `TaylorIOModel` for kind ``"io"``. Only a regular file is opened; every
    field is checked before anything is built, and nothing is executed.
    """
    kind, section, doc = read_document(path, tuple(_KINDS))
    if kind not in _KINDS:  # pragma: no cover - read_document refuses unknown kinds
        raise ModelFileError(f"{Path(path).name}: no estimator reads kind {kind!r}.")
    model = _KINDS[kind].from_dict(section, Path(path).name)
    model.diagnostics_, model.provenance_ = doc["diagnostics"], doc["provenance"]
    return model
