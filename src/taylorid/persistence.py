"""`save_model` and `load_model`: model files of either kind, by the file's ``"kind"``.

The one place that knows both estimators; each writes and reads its own
section (`TaylorModel.to_dict`, `TaylorIOModel.to_dict`) inside the envelope
of `taylorid.modelfile`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ._validation import check_is_fitted
from .iomodel import TaylorIOModel
from .model import TaylorModel
from .modelfile import read_document

__all__ = ["load_model", "save_model"]

_KINDS: dict[str, Any] = {"state": TaylorModel, "io": TaylorIOModel}


def save_model(
    model: TaylorModel | TaylorIOModel,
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
    if not isinstance(model, TaylorModel | TaylorIOModel):
        raise TypeError(f"save_model takes a TaylorModel or TaylorIOModel, not {type(model)}.")
    model.save(path, provenance=provenance, inputs=inputs)


def load_model(path: str | Path) -> TaylorModel | TaylorIOModel:
    """Read a model file written by `save_model`; validate it; return the fitted model.

    A `TaylorModel` for kind ``"state"`` (and every version-1 file), a
    `TaylorIOModel` for kind ``"io"``. Only a regular file is opened; every
    field is checked before anything is built, and nothing is executed.
    """
    kind, section, doc = read_document(path)
    model = _KINDS[kind].from_dict(section, Path(path).name)
    model.diagnostics_, model.provenance_ = doc["diagnostics"], doc["provenance"]
    return model
