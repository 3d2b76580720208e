"""Data files in, model files in and out.

Data: CSV/TSV/whitespace text, Parquet (``taylorid[parquet]``), MATLAB
``.mat`` (v5 through SciPy; v7.3 through ``taylorid[hdf5]``), NumPy ``.npz``.
Every reader returns a `Table` (column names and a float64 array) and
names the file, column and row of anything it cannot read.

Models: a versioned JSON format (``docs/model-format.md``), written
atomically and validated on load. Loading never executes code: no pickle, no
eval; extra basis terms are stored by kind from a fixed registry.
"""

from __future__ import annotations

import csv
import datetime as _dt
import hashlib
import json
import math
import os
import re
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import DataError, ModelFileError

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "Table",
    "atomic_write_text",
    "file_sha256",
    "load_model",
    "parquet_chunks",
    "read_table",
    "save_model",
]

FORMAT_NAME = "taylorid-model"
#: Version 2 added ``"kind"``: ``"state"`` (a `TaylorModel`, as in version 1) or
#: ``"io"`` (a `TaylorIOModel`); version-1 files are read as kind ``"state"``.
FORMAT_VERSION = 2


# ------------------------------------------------------------------------ data files
@dataclass
class Table:
    """Named float columns read from a data file (time along axis 0)."""

    names: list[str]
    data: np.ndarray
    path: Path

    def column_index(self, spec: str | int) -> int:
        """Index of a column given by name or by 0-based index (``"3"`` or ``3``)."""
        if isinstance(spec, int | np.integer):
            idx = int(spec)
        elif spec in self.names:
            return self.names.index(spec)
        elif isinstance(spec, str) and re.fullmatch(r"\d+", spec):
            idx = int(spec)
        else:
            raise DataError(
                f"{self.path.name} has no column {spec!r}; its columns are: "
                f"{', '.join(self.names)} (or give a 0-based index)."
            )
        if not 0 <= idx < len(self.names):
            raise DataError(
                f"{self.path.name} has {len(self.names)} columns (0..{len(self.names) - 1}); "
                f"column index {idx} is out of range."
            )
        return idx

    def columns(self, specs: Sequence[str | int]) -> tuple[np.ndarray, list[str]]:
        """The selected columns as an (N, k) array and their names."""
        idx = [self.column_index(s) for s in specs]
        return self.data[:, idx], [self.names[i] for i in idx]


def read_table(path: str | Path) -> Table:
    """Read a data file by its suffix: .csv .tsv .txt .dat .parquet .mat .npz.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "log.csv"
    >>> _ = p.write_text("t,x\\n0,1.5\\n0.1,2.5\\n")
    >>> tab = read_table(p)
    >>> tab.names, tab.data.tolist()
    (['t', 'x'], [[0.0, 1.5], [0.1, 2.5]])
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"data file not found: {path}")
    if path.is_dir():
        raise DataError(f"{path} is a folder, not a data file.")
    suffix = path.suffix.lower()
    if suffix in (".csv", ".tsv", ".txt", ".dat"):
        return _read_text(path)
    if suffix == ".parquet":
        return _read_parquet(path)
    if suffix == ".mat":
        return _read_mat(path)
    if suffix == ".npz":
        return _read_npz(path)
    raise DataError(
        f"{path.name}: unknown data format {suffix or '(no suffix)'!r}; "
        f"use .csv, .tsv, .txt, .dat, .parquet, .mat or .npz."
    )


def _sniff(path: Path) -> tuple[str | None, bool, list[str], list[str]]:
    """Delimiter (None = whitespace), whether the first row is a header, names, first cells."""
    with open(path, newline="", encoding="utf-8-sig") as fh:
        first = fh.readline()
    if not first.strip():
        raise DataError(f"{path.name} is empty.")
    if "\t" in first:
        delim: str | None = "\t"
    elif "," in first:
        delim = ","
    elif ";" in first:
        delim = ";"
    else:
        delim = None
    cells = next(csv.reader([first], delimiter=delim)) if delim else first.split()
    cells = [c.strip() for c in cells]

    def is_num(c: str) -> bool:
        try:
            float(c)
            return True
        except ValueError:
            return False

    header = not all(is_num(c) for c in cells if c)
    names = cells if header else [f"col{i}" for i in range(len(cells))]
    return delim, header, names, cells


def _read_text(path: Path) -> Table:
    """Fast path with ``np.loadtxt``; on failure, a careful pass that names the bad cell.

    Empty cells are missing values (NaN; the model's input checks then name
    them if such a column is used); unnamed empty trailing columns (a comma at
    the end of every line) are dropped; any other non-numeric cell is an error.
    """
    delim, header, names, cells = _sniff(path)
    keep = [i for i, (n, c) in enumerate(zip(names, cells, strict=True)) if (n if header else c)]
    try:
        data = np.loadtxt(
            path,
            delimiter=delim,
            skiprows=1 if header else 0,
            dtype=np.float64,
            ndmin=2,
            usecols=keep,
            encoding="utf-8-sig",
        )
    except ValueError:
        data = _read_text_careful(path, delim, header, names, keep)
    if data.shape[1] != len(keep):
        raise DataError(
            f"{path.name}: the header has {len(keep)} columns but the rows have {data.shape[1]}."
        )
    return Table([names[i] if header else f"col{j}" for j, i in enumerate(keep)], data, path)


def _read_text_careful(
    path: Path, delim: str | None, header: bool, names: list[str], keep: list[int]
) -> np.ndarray:
    rows = []
    with open(path, newline="", encoding="utf-8-sig") as fh:
        reader = csv.reader(fh, delimiter=delim) if delim else (line.split() for line in fh)
        for r, row in enumerate(reader):
            if (header and r == 0) or not row or not any(c.strip() for c in row):
                continue
            if len(row) < len(names) and delim is not None:
                row = row + [""] * (len(names) - len(row))
            if len(row) != len(names):
                raise DataError(
                    f"{path.name}: line {r + 1} has {len(row)} fields, expected {len(names)}."
                )
            vals = []
            for c in keep:
                cell = row[c].strip()
                if cell == "":
                    vals.append(math.nan)
                    continue
                try:
                    vals.append(float(cell))
                except ValueError:
                    label = names[c] if header else f"col{c}"
                    raise DataError(
                        f"{path.name}: non-numeric value {cell!r} in column '{label}' "
                        f"(index {keep.index(c)}), line {r + 1}."
                    ) from None
            rows.append(vals)
    if not rows:
        raise DataError(f"{path.name} has a header but no data rows.")
    return np.asarray(rows, dtype=np.float64)


def _read_parquet(path: Path) -> Table:
    from ._optional import require

    pq = require("pyarrow.parquet")
    tab = pq.read_table(path)
    names = [str(n) for n in tab.column_names]
    cols = []
    for name in names:
        col = tab.column(name).to_numpy(zero_copy_only=False)
        try:
            cols.append(np.asarray(col, dtype=np.float64))
        except (TypeError, ValueError):
            raise DataError(f"{path.name}: column '{name}' is not numeric.") from None
    return Table(names, np.column_stack(cols) if cols else np.zeros((0, 0)), path)


def _vector_columns(path: Path, items: list[tuple[str, Any]]) -> Table:
    names, cols, n = [], [], None
    skipped = []
    for key, val in items:
        arr = np.asarray(val)
        if arr.dtype.kind not in "fiub" or arr.size <= 1:
            skipped.append(key)
            continue
        arr = arr.astype(np.float64)
        if arr.ndim == 2 and 1 in arr.shape:
            arr = arr.reshape(-1)
        if arr.ndim == 1:
            parts = [(key, arr)]
        elif arr.ndim == 2:
            arr = arr if n is None or arr.shape[0] == n else arr.T
            parts = [(f"{key}[{j}]", arr[:, j]) for j in range(arr.shape[1])]
        else:
            skipped.append(key)
            continue
        for nm, col in parts:
            if n is None:
                n = col.shape[0]
            if col.shape[0] != n:
                raise DataError(
                    f"{path.name}: variable '{nm}' has {col.shape[0]} samples, others have {n}."
                )
            names.append(nm)
            cols.append(col)
    if not cols:
        raise DataError(f"{path.name} holds no numeric vectors (found: {', '.join(skipped)}).")
    return Table(names, np.column_stack(cols), path)


def _read_mat(path: Path) -> Table:
    import scipy.io

    try:
        mat = scipy.io.loadmat(path)
    except NotImplementedError:  # MATLAB v7.3 is HDF5
        from ._optional import require

        h5py = require("h5py")
        with h5py.File(path, "r") as fh:
            items = [(k, np.asarray(fh[k]).T) for k in fh if isinstance(fh[k], h5py.Dataset)]
        return _vector_columns(path, items)
    except ValueError as exc:
        raise DataError(f"{path.name} is not a readable MATLAB file: {exc}") from None
    items = [(k, v) for k, v in mat.items() if not k.startswith("__")]
    return _vector_columns(path, items)


def _read_npz(path: Path) -> Table:
    try:
        with np.load(path, allow_pickle=False) as npz:
            items = [(k, npz[k]) for k in npz.files]
    except ValueError as exc:
        raise DataError(f"{path.name}: {exc}") from None
    return _vector_columns(path, items)


def parquet_chunks(
    path: str | Path,
    states: Sequence[str],
    inputs: Sequence[str] = (),
    derivatives: Sequence[str] = (),
    outputs: Sequence[str] = (),
    *,
    batch_rows: int = 65_536,
) -> Any:
    """A re-startable chunk source for `TaylorModel.fit_stream` over a Parquet file.

    Each call of the returned function re-opens the file and yields
    ``(x, u, x_dot, y)`` from its record batches (row groups), reading only the
    named columns.
    """
    from ._optional import require

    pq = require("pyarrow.parquet")
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"data file not found: {path}")
    cols = [*states, *inputs, *derivatives, *outputs]
    have = pq.ParquetFile(path).schema_arrow.names
    missing = [c for c in cols if c not in have]
    if missing:
        raise DataError(
            f"{path.name} has no column {missing[0]!r}; its columns are: {', '.join(have)}."
        )

    def chunks() -> Any:
        pf = pq.ParquetFile(path)
        for batch in pf.iter_batches(batch_size=batch_rows, columns=cols):
            arr = np.column_stack([batch.column(c).to_numpy(zero_copy_only=False) for c in cols])
            arr = arr.astype(np.float64, copy=False)
            a, b, c = (
                len(states),
                len(states) + len(inputs),
                len(states) + len(inputs) + len(derivatives),
            )
            yield (
                arr[:, :a],
                arr[:, a:b] if inputs else None,
                arr[:, b:c],
                arr[:, c:] if outputs else None,
            )

    return chunks


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file, in hex."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename.

    A failure at any point leaves an existing ``path`` untouched.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


# ----------------------------------------------------------------------- model files
def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items() if not str(k).startswith("_")}
    if isinstance(v, np.integer | bool | np.bool_):
        return v.item() if hasattr(v, "item") else v
    if isinstance(v, float | np.floating):
        f = float(v)
        return f if math.isfinite(f) else str(f)  # "inf", "-inf", "nan": strict JSON
    if isinstance(v, int | str) or v is None:
        return v
    return repr(v)


def _solver_spec(solver: Any) -> dict[str, Any]:
    params = solver.get_params(deep=False) if hasattr(solver, "get_params") else {}
    return {"name": getattr(solver, "name", type(solver).__name__), "params": _jsonable(params)}


def save_model(model: Any, path: str | Path, *, provenance: dict[str, Any] | None = None) -> None:
    """Write a fitted `TaylorModel` or `TaylorIOModel` to ``path`` as versioned JSON, atomically.

    Refuses models whose extra terms are Python callables (they cannot be
    stored without code); use `Term` objects instead.
    """
    from . import __version__
    from ._validation import check_is_fitted
    from .iomodel import TaylorIOModel

    check_is_fitted(model)
    if isinstance(model, TaylorIOModel):
        from .modelfile import to_dict

        section, kind = to_dict(model), "io"
    else:
        section, kind = _state_section(model), "state"
    doc = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "kind": kind,
        "taylorid_version": __version__,
        "model": section,
        "diagnostics": model.diagnostics_,
        "provenance": {
            "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            **(provenance or {}),
        },
    }
    text = json.dumps(_jsonable(doc), indent=1, allow_nan=False) + "\n"
    atomic_write_text(path, text)


def _state_section(model: Any) -> dict[str, Any]:
    """The ``model`` section of a `TaylorModel` (kind ``"state"``)."""
    terms = []
    for label, term in zip(
        [nm for nm, _, _ in model.library_._extra], model.library_.terms_, strict=True
    ):
        if term is None:
            raise ModelFileError(
                f"Cannot save extra term {label!r}: it is a Python callable. Only Term objects "
                f"(kinds sign, tanh, abs, sin, cos, abs_times) can be saved; for example "
                f"Term('tanh', 1, 0.01)."
            )
        terms.append(term.to_dict())
    diff = model.differentiation_
    return {
        "time": model.time,
        "formulation": model.formulation,
        "degrees": list(model.library_.degrees_),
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
        "solver": _solver_spec(model.solver_),
    }


def _fail(path: Path, why: str) -> ModelFileError:
    return ModelFileError(f"{path.name} is not a usable taylorid model file: {why}")


def load_model(path: str | Path) -> Any:
    """Read a model file written by `save_model`; validate it; return the fitted model.

    A `TaylorModel` for kind ``"state"`` (and every version-1 file), a
    `TaylorIOModel` for kind ``"io"``.
    """
    from .basis import MonomialLibrary, Term
    from .derivatives import get_differentiator
    from .model import TaylorModel

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"model file not found: {path}")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise _fail(path, "it is not UTF-8 text.") from None
    except json.JSONDecodeError as exc:
        raise _fail(
            path,
            f"invalid JSON at line {exc.lineno}, column {exc.colno} (truncated or corrupted?).",
        ) from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT_NAME:
        raise _fail(path, f"the 'format' field is not {FORMAT_NAME!r}.")
    version = doc.get("version")
    if not isinstance(version, int):
        raise _fail(path, "the 'version' field is missing or not an integer.")
    if version > FORMAT_VERSION:
        raise _fail(
            path,
            f"it is format version {version}, written by a newer taylorid "
            f"({doc.get('taylorid_version', '?')}); this one reads versions up to "
            f"{FORMAT_VERSION}. Upgrade taylorid.",
        )
    if version < 1:
        raise _fail(path, f"unknown format version {version}.")
    kind = doc.get("kind", "state") if version >= 2 else "state"
    if kind == "io":
        from .modelfile import from_dict

        model = from_dict(doc.get("model"), path.name)
        model.diagnostics_ = (
            doc.get("diagnostics", {}) if isinstance(doc.get("diagnostics"), dict) else {}
        )
        model.provenance_ = (
            doc.get("provenance", {}) if isinstance(doc.get("provenance"), dict) else {}
        )
        return model
    if kind != "state":
        raise _fail(path, f"the 'kind' field must be 'state' or 'io', got {str(kind)[:40]!r}.")
    m = doc.get("model")
    if not isinstance(m, dict):
        raise _fail(path, "the 'model' section is missing.")
    required = [
        "time",
        "degrees",
        "state_names",
        "input_names",
        "output_names",
        "support",
        "powers",
        "feature_names",
        "coef",
    ]
    missing = [k for k in required if k not in m]
    if missing:
        raise _fail(path, f"the 'model' section lacks {', '.join(missing)}.")

    def arr(key: str, ndim: int, optional: bool = False) -> np.ndarray | None:
        v = m.get(key)
        if v is None:
            if optional:
                return None
            raise _fail(path, f"'{key}' is missing.")
        try:
            a = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError):
            raise _fail(path, f"'{key}' is not numeric.") from None
        if a.ndim != ndim:
            raise _fail(path, f"'{key}' should have {ndim} dimension(s), has {a.ndim}.")
        return a

    try:
        terms = [Term.from_dict(t) for t in m.get("extra_terms", [])]
    except (KeyError, TypeError, ValueError) as exc:
        raise _fail(path, f"bad extra term: {exc}") from None
    names = (list(m["state_names"]), list(m["input_names"]), list(m["output_names"]))
    n, k_in, q = (len(x) for x in names)
    try:
        lib = MonomialLibrary(tuple(int(d) for d in m["degrees"]), False, terms)._fit_p(n + k_in)
    except (TypeError, ValueError) as exc:
        raise _fail(path, f"bad basis: {exc}") from None
    support = np.asarray(m["support"], dtype=bool)
    if support.shape != (lib.n_output_features_,):
        raise _fail(
            path, f"'support' has {support.size} entries, the basis {lib.n_output_features_}."
        )
    feats = [
        nm for nm, s in zip(lib.get_feature_names(names[0] + names[1]), support, strict=True) if s
    ]
    if feats != list(m["feature_names"]):
        raise _fail(path, "the feature names do not match the basis the file describes.")
    powers = lib.powers_[support[: lib.powers_.shape[0]]]
    if np.asarray(m["powers"]).reshape(-1, n + k_in).tolist() != powers.tolist():
        raise _fail(path, "the stored exponents do not match the basis the file describes.")
    coef = arr("coef", 2)
    L = int(support.sum())
    if coef.shape != (n, L):
        raise _fail(path, f"'coef' has shape {coef.shape}, expected {(n, L)}.")
    coef_out = arr("coef_output", 2, optional=True)
    if (coef_out is None) != (q == 0) or (coef_out is not None and coef_out.shape != (q, L)):
        raise _fail(path, f"'coef_output' does not match {q} outputs and {L} terms.")
    if not np.all(np.isfinite(coef)):
        raise _fail(path, "'coef' holds non-finite values.")

    model = TaylorModel(
        degrees=tuple(int(d) for d in m["degrees"]),
        extra_terms=terms or None,
        time=str(m["time"]),
        formulation=str(m.get("formulation", "derivative")),
    )
    model.library_, model.support_ = lib, support
    model.state_names_, model.input_names_, model.output_names_ = names
    model.n_states_, model.n_inputs_, model.n_outputs_ = n, k_in, q
    model.n_features_in_ = n + k_in
    model.powers_, model.feature_names_ = powers, feats
    model.coef_, model.coef_output_ = coef, coef_out
    model.coef_stderr_ = arr("coef_stderr", 2, optional=True)
    model.coef_output_stderr_ = arr("coef_output_stderr", 2, optional=True)
    model.column_rms_ = arr("column_rms", 1, optional=True)
    if model.column_rms_ is None:
        model.column_rms_ = np.ones(L)
    model.target_rms_ = arr("target_rms", 1, optional=True)
    if model.target_rms_ is None:
        model.target_rms_ = np.ones(n + q)
    scale = arr("state_scale", 1, optional=True)
    model.state_scale_ = np.ones(n) if scale is None else scale
    dname = m.get("differentiation")
    model.differentiation_ = get_differentiator(dname if isinstance(dname, str) else None)
    model.solver_ = None
    model.diagnostics_ = doc.get("diagnostics", {})
    model.provenance_ = doc.get("provenance", {})
    return model
