"""Data files in: readers and re-readable chunk sources.

CSV/TSV/whitespace text, Parquet (``taylorid[parquet]``), MATLAB ``.mat``
(v5 through SciPy; v7.3 through ``taylorid[hdf5]``), NumPy ``.npz``. Every
reader returns a `Table` (column names and a float64 array) and names the
file, column and row of anything it cannot read. Model files are
`taylorid.modelfile`'s; safe reads and writes are `taylorid.files`'.
"""

from __future__ import annotations

import codecs
import csv
import datetime as _dt
import hashlib
import inspect
import io
import math
import re
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import DataError
from ..utils._registry import Registry
from ..utils._validation import NUMBER, shown_names
from ._safe import MAX_READ_BYTES, atomic_write_text, check_readable, file_sha256

__all__ = [
    "Table",
    "atomic_write_text",
    "file_sha256",
    "parquet_chunks",
    "read_table",
]


# ------------------------------------------------------------------------ data files
@dataclass
class Table:
    """Named float columns read from a data file (time along axis 0)."""

    names: list[str]
    data: np.ndarray
    path: Path
    #: SHA-256 of the bytes the table was parsed from (a built-in reader's one read of the
    #: file); None from a reader registered by path, whose digest is one more read.
    sha256: str | None = None

    def digest(self) -> str:
        """SHA-256 of the file: the bytes it was read from, or the file read once more."""
        return self.sha256 if self.sha256 is not None else file_sha256(self.path)

    def column_index(self, spec: str | int) -> int:
        """Index of a column given by name or by 0-based index (``"3"`` or ``3``).

        A name that heads two columns, or a blank name, is refused: give the index.
        """
        if isinstance(spec, int | np.integer):
            idx = int(spec)
        elif isinstance(spec, str) and spec.strip() and spec in self.names:
            hits = [i for i, n in enumerate(self.names) if n == spec]
            if len(hits) > 1:
                raise DataError(
                    f"{self.path.name}: column name {spec!r} appears {len(hits)} times "
                    f"(indices {', '.join(map(str, hits))}); give the column by index."
                )
            return hits[0]
        elif isinstance(spec, str) and re.fullmatch(r"\d+", spec):
            idx = int(spec)
        elif isinstance(spec, str) and not spec.strip():
            raise DataError(f"{self.path.name}: a blank column name was asked for; give an index.")
        else:
            raise DataError(
                f"{self.path.name} has no column {spec!r}; its columns are: "
                f"{shown_names(self.names)} (or give a 0-based index)."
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
        return self.data[:, idx], [self.names[i] or f"col{i}" for i in idx]


def read_table(path: str | Path, *, max_bytes: int = MAX_READ_BYTES) -> Table:
    """Read a data file by its suffix: .csv .tsv .txt .dat .parquet .mat .npz.

    Only regular files of at most ``max_bytes`` are opened. Text files are read
    strictly: every row has as many fields as the header (else an error names
    the line), numbers are plain decimals (no ``1_000``), empty cells are
    missing values (NaN), and a column of ISO 8601 date-times becomes seconds
    since its first row. Duplicate or blank column names are an error when
    such a column is asked for by name.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "log.csv"
    >>> _ = p.write_text("t,x\\n0,1.5\\n0.1,2.5\\n")
    >>> tab = read_table(p)
    >>> tab.names, tab.data.tolist()
    (['t', 'x'], [[0.0, 1.5], [0.1, 2.5]])
    """
    path = check_readable(path, "data file", max_bytes)
    suffix = path.suffix.lower()
    reader = _READERS.get(suffix)
    if reader is None:
        raise DataError(
            f"{path.name}: unknown data format {suffix or '(no suffix)'!r}; "
            f"use {', '.join(list_readers()[:-1])} or {list_readers()[-1]}."
        )
    if not _READERS.is_builtin(suffix):
        table = reader(path)
        if not isinstance(table, Table):
            raise DataError(
                f"{path.name}: the reader registered for {suffix!r} returned "
                f"{type(table).__name__}, not a Table."
            )
        return table
    with open(path, "rb") as fh:  # one read: parsed and digested from the same bytes
        source = _Digest(fh)
        table = _ONE_READ[suffix](path, source)
        table.sha256 = source.finish()
    return table


class _Digest(io.RawIOBase):
    """A binary file whose bytes are hashed as a parser reads them, in order."""

    def __init__(self, fh: Any) -> None:
        self._fh, self._hash = fh, hashlib.sha256()

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        n = self._fh.readinto(buffer)
        if n:
            self._hash.update(memoryview(buffer)[:n])
        return n

    def finish(self) -> str:
        """The digest of the whole file: what the parser left unread is read and hashed."""
        for block in iter(lambda: self._fh.read(1 << 20), b""):
            self._hash.update(block)
        return self._hash.hexdigest()


def _suffix_rule(suffix: Any) -> str | None:
    if not (isinstance(suffix, str) and suffix.startswith(".") and suffix == suffix.lower()):
        return "is lower case and starts with '.'"
    if not suffix[1:].isalnum():
        return "is '.' and letters or digits"
    return None


def _check_reader(suffix: str, reader: Any) -> None:
    """The reader protocol: a callable taking the path (checked by its signature here, its
    result by `read_table`)."""
    if not callable(reader):
        raise TypeError(f"register_reader({suffix!r}, ...) takes a callable.")
    try:
        inspect.signature(reader).bind(Path("probe" + suffix))
    except TypeError:
        raise TypeError(
            f"register_reader({suffix!r}, ...): the reader must take one argument, the path."
        ) from None
    except ValueError:  # a builtin without a signature: checked by what it returns
        pass


_READERS: Registry[Callable[[Path], Table]] = Registry(
    "reader", check=_check_reader, name_rule=_suffix_rule
)
#: The built-in readers' one-read forms, ``(path, source) -> Table``: they parse the bytes
#: of ``source`` (read once, in order) where `read_table` takes the file's digest too.
_ONE_READ: dict[str, Callable[[Path, Any], Table]] = {}


def register_reader(suffix: str, reader: Callable[[Path], Table], *, replace: bool = False) -> None:
    """Register ``reader(path) -> Table`` for files ending in ``suffix`` (``".csv"``).

    `read_table` checks the path (a regular file within the size budget) before any
    reader sees it, so a reader only parses; what it returns is checked to be a
    `Table`. A built-in suffix is replaced only with ``replace=True``.

    Examples
    --------
    >>> register_reader(".csv", print)
    Traceback (most recent call last):
    ...
    ValueError: reader '.csv' is built in; pass replace=True to replace it.
    """
    _READERS.add(suffix, reader, replace=replace)


def unregister_reader(suffix: str) -> None:
    """Remove a registered reader; a replaced built-in suffix gets its own reader back."""
    _READERS.remove(suffix)


def list_readers() -> list[str]:
    """The suffixes `read_table` reads, in registration order."""
    return list(_READERS)


def _sniff(path: Path) -> tuple[str | None, bool, list[str], list[str]]:
    """Delimiter (None = whitespace), whether the first row is a header, names, first cells."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            first = fh.readline(1 << 20)
    except UnicodeDecodeError:
        raise DataError(f"{path.name} is not UTF-8 text: {_bad_utf8(path)}") from None
    if not first.strip():
        raise DataError(f"{path.name} is empty (its first line is blank).")
    if "\x00" in first:
        raise DataError(f"{path.name} is not a text file (it holds NUL bytes).")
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
    header = not all(NUMBER.fullmatch(c) for c in cells if c)
    names = cells if header else [f"col{i}" for i in range(len(cells))]
    return delim, header, names, cells


#: The suffixes whose files are text, read by `_read_text`.
TEXT_SUFFIXES = (".csv", ".tsv", ".txt", ".dat")


@dataclass
class Peek:
    """A text file's header names and its row count, read without parsing it."""

    names: list[str]
    rows: int
    path: Path

    def check_columns(self, wanted: Sequence[str | int]) -> None:
        """Refuse a column the file does not have (the same line `Table.columns` gives)."""
        empty = Table(self.names, np.empty((0, len(self.names))), self.path)
        for spec in wanted:
            empty.column_index(spec)


def peek_header(path: str | Path) -> Peek | None:
    """The header and line count of a text data file (`Peek`), or ``None`` for the binary
    formats and readers registered by users.

    What decides that a file lacks a column, or is too short for a model (its rows
    against the coefficients), is known before the file is parsed: this reads the
    header and counts the lines in blocks (no parsing, no arrays).
    """
    path = check_readable(path, "data file")
    suffix = path.suffix.lower()
    if suffix not in TEXT_SUFFIXES or not _READERS.is_builtin(suffix):
        return None
    _, header, names, _ = _sniff(path)
    lines, last = 0, b"\n"
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            lines += block.count(b"\n")
            last = block[-1:]
    lines += last != b"\n"  # a last line without its line break
    return Peek(names, max(lines - bool(header), 0), path)


def _read_text(path: Path, source: Any = None) -> Table:
    """Fast path with ``np.loadtxt``; on any doubt, a careful pass that names the bad cell.

    ``source``: the file's bytes, read once (`read_table`); without it the path is
    opened. Unnamed trailing columns that hold no values (a comma at the end of every
    line) are dropped.
    """
    delim, header, names, _ = _sniff(path)
    text = None
    if source is not None:
        text = io.TextIOWrapper(io.BufferedReader(source), encoding="utf-8-sig", newline="")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "no data": said below, with the file
            data = np.loadtxt(
                path if text is None else text,
                delimiter=delim,
                skiprows=1 if header else 0,
                dtype=np.float64,
                ndmin=2,
                encoding="utf-8-sig" if text is None else None,
            )
        if data.shape[1] != len(names) or (header and data.shape[0] == 0):
            raise ValueError("field count")
    except (ValueError, UnicodeDecodeError):
        data = _read_text_careful(path, delim, header, names)
    keep = len(names)
    while keep and (not header or not names[keep - 1]) and np.isnan(data[:, keep - 1]).all():
        keep -= 1
    return Table(names[:keep], data[:, :keep], path)


def _read_text_careful(path: Path, delim: str | None, header: bool, names: list[str]) -> np.ndarray:
    width = len(names)
    cols: list[list[float]] = [[] for _ in range(width)]
    stamps: dict[int, _dt.datetime] = {}  # first date-time of each date-time column
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh, delimiter=delim) if delim else (line.split() for line in fh)
            for r, row in enumerate(reader):
                if (header and r == 0) or not row or not any(c.strip() for c in row):
                    continue
                if len(row) != width:
                    raise DataError(
                        f"{path.name}: line {r + 1} has {len(row)} fields, the header {width}; "
                        f"every row must have one field per column."
                    )
                for c, raw in enumerate(row):
                    cell = raw.strip()
                    if cell == "":
                        cols[c].append(math.nan)
                    elif c not in stamps and NUMBER.fullmatch(cell):
                        cols[c].append(float(cell))
                    else:
                        cols[c].append(_seconds(cell, c, stamps, path, names, header, r, cols[c]))
    except UnicodeDecodeError:  # the sniffer decoded the first line only
        raise DataError(f"{path.name} is not UTF-8 text: {_bad_utf8(path)}") from None
    if not cols or not cols[0]:
        raise DataError(f"{path.name} has a header but no data rows.")
    return np.column_stack([np.asarray(c, dtype=np.float64) for c in cols])


def _bad_utf8(path: Path, piece: int = 1 << 16) -> str:
    """Where a text file first stops being UTF-8: line and byte, read in bounded pieces.

    Text decoding is buffered, so the reader's error does not say where; this
    decodes the bytes again a piece at a time (a long line is never held whole).
    """
    decoder = codecs.getincrementaldecoder("utf-8")()  # a BOM is UTF-8 too: bytes count from 1
    line, col = 1, 0  # the line being read, and its bytes before this piece
    with open(path, "rb") as fh:
        while True:
            chunk = fh.read(piece)
            pending = len(decoder.getstate()[0])  # bytes of a character cut by the last piece
            try:
                decoder.decode(chunk, final=not chunk)
            except UnicodeDecodeError as exc:
                at = exc.start - pending  # the bad byte's offset in `chunk` (< 0: cut before it)
                before = chunk[: max(at, 0)]
                n = before.count(b"\n")
                byte = at - (before.rfind(b"\n") + 1) if n else col + at
                return (
                    f"line {line + n}, byte {byte + 1} ({exc.reason}); is it a binary file, "
                    f"or text in another encoding?"
                )
            if not chunk:
                return "a byte sequence that is not UTF-8."
            n = chunk.count(b"\n")
            line += n
            col = len(chunk) - (chunk.rfind(b"\n") + 1) if n else col + len(chunk)


def _seconds(
    cell: str,
    c: int,
    stamps: dict[int, _dt.datetime],
    path: Path,
    names: list[str],
    header: bool,
    r: int,
    done: list[float],
) -> float:
    """A date-time cell as seconds since its column's first date-time; else the error."""
    label = (names[c] or f"(blank name, index {c})") if header else f"col{c}"
    try:
        when = _dt.datetime.fromisoformat(cell.replace("Z", "+00:00"))
    except ValueError:
        when = None
    if when is None or (c not in stamps and any(not math.isnan(v) for v in done)):
        hint = " (no '_' digit separators)" if "_" in cell else ""
        raise DataError(
            f"{path.name}: non-numeric value {cell[:40]!r} in column '{label}' "
            f"(index {c}), line {r + 1}{hint}."
        )
    if c not in stamps:
        stamps[c] = when
    try:
        return (when - stamps[c]).total_seconds()
    except TypeError:  # one time-zone-aware stamp among naive ones
        raise DataError(
            f"{path.name}: column '{label}' mixes date-times with and without a time zone "
            f"(line {r + 1})."
        ) from None


def _read_parquet(path: Path, source: Any = None) -> Table:
    from ..utils._optional import require

    pq = require("pyarrow.parquet")
    try:
        tab = pq.read_table(path if source is None else io.BytesIO(source.read()))
    except Exception as exc:  # pyarrow's parser on untrusted bytes raises its own classes
        raise DataError(f"{path.name} is not a readable Parquet file: {exc}") from None
    names = [str(n) for n in tab.column_names]
    cols = []
    for name in names:
        col = np.asarray(tab.column(name).to_numpy(zero_copy_only=False))
        cols.append(_numeric(col, path, name))
    return Table(names, np.column_stack(cols) if cols else np.zeros((0, 0)), path)


def _numeric(col: np.ndarray, path: Path, name: str) -> np.ndarray:
    """A column as float64: date-times as seconds since the first, durations as seconds."""
    if col.dtype.kind == "M":
        t = col.astype("datetime64[ns]")
        ok = ~np.isnat(t)
        out = np.full(t.shape, np.nan)
        if ok.any():
            out[ok] = (t[ok] - t[ok][0]).astype(np.int64) / 1e9
        return out
    if col.dtype.kind == "m":
        return col.astype("timedelta64[ns]").astype(np.int64) / 1e9
    try:
        return np.asarray(col, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(f"{path.name}: column '{name}' is not numeric.") from None


def _vector_columns(path: Path, items: list[tuple[str, Any]]) -> Table:
    names, cols, n = [], [], None
    skipped = []
    for key, val in items:
        arr = np.asarray(val)
        if arr.dtype.kind not in "fiubMm" or arr.size <= 1:
            skipped.append(key)
            continue
        arr = _numeric(arr, path, key)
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


def _read_mat(path: Path, source: Any = None) -> Table:
    import scipy.io

    raw = None if source is None else io.BytesIO(source.read())  # compact: held once
    try:
        mat = scipy.io.loadmat(path if raw is None else raw)
    except NotImplementedError:  # MATLAB v7.3 is HDF5
        from ..utils._optional import require

        h5py = require("h5py")
        try:
            with h5py.File(path if raw is None else raw, "r") as fh:
                items = [(k, np.asarray(fh[k]).T) for k in fh if isinstance(fh[k], h5py.Dataset)]
        except Exception as exc:  # h5py on untrusted bytes raises its own classes
            raise DataError(f"{path.name} is not a readable MATLAB v7.3 file: {exc}") from None
        return _vector_columns(path, items)
    except Exception as exc:  # truncated, empty or text files raise whatever SciPy meets
        why = str(exc).strip() or type(exc).__name__
        raise DataError(f"{path.name} is not a readable MATLAB file: {why}") from None
    items = [(k, v) for k, v in mat.items() if not k.startswith("__")]
    return _vector_columns(path, items)


def _read_npz(path: Path, source: Any = None) -> Table:
    try:
        fh = open(path, "rb") if source is None else io.BytesIO(source.read())
        with fh, np.load(fh, allow_pickle=False) as npz:
            items = [(k, npz[k]) for k in npz.files]
    except Exception as exc:  # zip and .npy headers from untrusted bytes
        why = str(exc).strip() or type(exc).__name__
        raise DataError(f"{path.name} is not a readable .npz file: {why}") from None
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
    from ..utils._optional import require

    pq = require("pyarrow.parquet")
    path = check_readable(path, "data file")
    cols = [*states, *inputs, *derivatives, *outputs]
    have = pq.ParquetFile(path).schema_arrow.names
    missing = [c for c in cols if c not in have]
    if missing:
        raise DataError(
            f"{path.name} has no column {missing[0]!r}; its columns are: {shown_names(have)}."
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


for _suffix, _reader in (
    *((sfx, _read_text) for sfx in TEXT_SUFFIXES),
    (".parquet", _read_parquet),
    (".mat", _read_mat),
    (".npz", _read_npz),
):
    _READERS.add(_suffix, _reader, builtin=True)
    _ONE_READ[_suffix] = _reader
