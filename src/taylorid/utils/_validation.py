"""Input checking shared by all estimators.

Messages say what is wrong and where (argument, column, row) and how to fix it.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..exceptions import DataError, NotFittedError, SamplingWarning

#: A plain decimal number: what ``float`` takes, less ``_`` digit separators and hex. The one
#: rule for numbers read from text (data files, frames of text, the CLI's ``--at`` and ``--u0``).
NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|[+-]?(nan|inf|infinity)", re.I)


def parse_numbers(text: str, what: str, count: int | None = None) -> np.ndarray:
    """Comma-separated finite numbers from ``text`` by the `NUMBER` rule; one line if not.

    Examples
    --------
    >>> parse_numbers("1, -2.5e-1", "--at").tolist()
    [1.0, -0.25]
    >>> parse_numbers("1_0", "--at")
    Traceback (most recent call last):
    ...
    taylorid.exceptions.DataError: --at: '1_0' is not a number (plain decimals: 1.5, -2e-3).
    """
    cells = [c.strip() for c in str(text).split(",") if c.strip()]
    for c in cells:
        if not NUMBER.fullmatch(c):
            raise DataError(f"{what}: {c!r} is not a number (plain decimals: 1.5, -2e-3).")
    values = np.array([float(c) for c in cells], dtype=np.float64)
    if not np.all(np.isfinite(values)):
        raise DataError(f"{what} takes finite numbers, got {text!r}.")
    if count is not None and values.shape != (count,):
        raise DataError(f"{what} takes {count} number(s) separated by commas, got {len(values)}.")
    return values


#: Column names a message lists before it says how many more there are.
SHOWN_NAMES = 24


def shown_names(names: Sequence[Any]) -> str:
    """Column names for a message: all of a few, the first `SHOWN_NAMES` of many.

    Examples
    --------
    >>> shown_names(["t", "u"])
    "'t', 'u'"
    >>> shown_names([f"x{i}" for i in range(30)]).endswith("and 6 more (30 columns)")
    True
    """
    head = ", ".join(repr(n) for n in names[:SHOWN_NAMES])
    more = len(names) - SHOWN_NAMES
    return head if more <= 0 else f"{head} and {more} more ({len(names)} columns)"


#: Longest name (of a state, input or output) a model takes.
MAX_NAME = 200


def name_problem(name: Any) -> str | None:
    """Why ``name`` cannot name a variable, or ``None``: the one rule for every name.

    A name is a printable string of 1 to `MAX_NAME` characters: no control
    characters, line breaks, escapes or invisible format characters (a
    zero-width space), so that every name a model is fitted with can be
    printed, saved and read back.
    """
    if not isinstance(name, str) or not name:
        return "must be a non-empty string"
    if len(name) > MAX_NAME:
        return f"is longer than {MAX_NAME} characters"
    if not name.isprintable():
        bad = next(c for c in name if not c.isprintable())
        return f"holds the unprintable character U+{ord(bad):04X}"
    return None


def check_names(names: Sequence[Any], what: str) -> list[str]:
    r"""``names`` as a list, each checked by `name_problem` and all distinct; one line if not.

    Examples
    --------
    >>> check_names(["x", "y"], "input")
    ['x', 'y']
    >>> check_names(["x\x1b[2J"], "input")
    Traceback (most recent call last):
    ...
    taylorid.exceptions.DataError: input name 'x\x1b[2J' holds the unprintable character ...
    """
    out = list(names)
    for nm in out:
        why = name_problem(nm)
        if why:
            raise DataError(f"{what} name {nm!r} {why}; use printable names (rename the column).")
    seen = {}
    for i, nm in enumerate(out):
        if nm in seen:
            raise DataError(f"{what} names repeat {nm!r} (positions {seen[nm]} and {i}).")
        seen[nm] = i
    return out


def column_names(a: Any) -> list[str] | None:
    """Column names of a pandas DataFrame (or Series), else ``None``."""
    cols = getattr(a, "columns", None)
    if cols is not None:
        return [str(c) for c in cols]
    name = getattr(a, "name", None)
    if name is not None and getattr(a, "ndim", 0) == 1:
        return [str(name)]
    return None


def as_2d(
    a: Any,
    name: str,
    *,
    allow_1d: bool = False,
    names: Sequence[str] | None = None,
    min_columns: int = 0,
) -> np.ndarray:
    """Convert ``a`` to a finite float64 array of shape (n_samples, n_columns).

    Parameters
    ----------
    a : array_like or DataFrame
        The data, time along axis 0.
    name : str
        The argument's name, used in messages (``"x"``, ``"u"``...).
    allow_1d : bool
        Accept a 1-D array as a single column.
    names : sequence of str, optional
        Column names for messages; defaults to ``name1, name2, ...``.
    min_columns : int
        Fewest columns accepted (outputs and states need one; inputs may have none).
    """
    if hasattr(a, "to_numpy") and not isinstance(a, np.ndarray):
        a = _frame_values(a, name)
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(f"{name} must be numeric: {_first_bad_cell(a)}.") from None
    except OverflowError:
        raise DataError(f"{name} holds a number too large for a float.") from None
    if arr.ndim == 1:
        if not allow_1d:
            raise DataError(
                f"Expected 2D array for {name}, got 1D array of length {arr.shape[0]} instead. "
                f"Reshape your data using {name}.reshape(-1, 1) if it has a single column."
            )
        arr = arr.reshape(-1, 1)
    elif arr.ndim != 2:
        raise DataError(f"Expected 2D array for {name} (n_samples, n_columns), got {arr.ndim}D.")
    if arr.shape[0] == 0:
        raise DataError(f"{name} has no samples (0 rows).")
    if arr.shape[1] < min_columns:
        raise DataError(f"{name} has no columns; it needs at least {min_columns}.")
    if names is not None and len(names) != arr.shape[1]:
        names = None  # a record of the wrong width: its columns are not the names' (said later)
    check_finite(arr, name, names)
    return arr


def _frame_values(a: Any, name: str) -> np.ndarray:
    """A frame's or Series' values as floats, each column checked by name first.

    A repeated column name, a date-time or time-delta column (pandas would give its
    integer nanoseconds) and a column of text are refused with the column's name.
    """
    cols = [str(c) for c in getattr(a, "columns", [getattr(a, "name", None) or name])]
    if len(set(cols)) != len(cols):
        twice = next(c for c in cols if cols.count(c) > 1)
        raise DataError(f"{name}: the column name {twice!r} repeats; each column needs its own.")
    dtypes = list(a.dtypes) if hasattr(a, "dtypes") and hasattr(a, "columns") else [a.dtype]
    for col, dtype in zip(cols, dtypes, strict=True):
        kind = getattr(dtype, "kind", "O")
        if kind in "mM":
            what = "date-times" if kind == "M" else "time differences"
            raise DataError(
                f"{name}: column {col!r} holds {what}, not a signal; give the sample times as t "
                f"(or dt), and signals as numbers."
            )
    if not any(getattr(d, "kind", "O") in "OSU" for d in dtypes):  # text: by the number rule
        try:
            return np.asarray(a.to_numpy(dtype=float), dtype=np.float64)
        except (TypeError, ValueError):
            pass  # a cell that is not a number: found and named below
    values = a.to_numpy().reshape(len(a), len(cols))
    for j, col in enumerate(cols):
        for i, v in enumerate(values[:, j]):
            if not _is_number(v):
                raise DataError(
                    f"{name}: column {col!r} is not numeric: row {i} holds {_shown(v)}."
                )
    return np.asarray(values, dtype=np.float64)


def _is_number(v: Any) -> bool:
    """A cell ``float`` takes, text by the `NUMBER` rule (no ``1_0``, no hex)."""
    if isinstance(v, str):
        return NUMBER.fullmatch(v.strip()) is not None
    try:
        float(v)
    except (TypeError, ValueError):
        return False
    return True


def _shown(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def _first_bad_cell(a: Any) -> str:
    """Where the first value that is not a number is (for lists of mixed values)."""
    try:
        rows = list(a)
    except TypeError:
        return f"got {_shown(a)}"
    for i, row in enumerate(rows):
        cells = row if isinstance(row, list | tuple | np.ndarray) else [row]
        for j, v in enumerate(cells):
            try:
                float(v)
            except (TypeError, ValueError):
                return f"row {i}, column {j} holds {_shown(v)}"
    return "its rows are not of one length"


def check_finite(arr: np.ndarray, name: str, names: Sequence[str] | None = None) -> None:
    """Raise a `DataError` naming the first non-finite value's column and row.

    Checks in row blocks, so no full-size boolean temporary is made.
    """
    step = 1 << 16
    for s in range(0, arr.shape[0], step):
        if not np.isfinite(arr[s : s + step]).all():
            break
    else:
        return
    bad = ~np.isfinite(arr)
    if bad.any():
        rows, cols = np.nonzero(bad)
        first = int(np.argmin(rows * arr.shape[1] + cols))
        row, col = int(rows[first]), int(cols[first])
        kind = "NaN" if np.isnan(arr[row, col]) else "inf"
        label = names[col] if names is not None and col < len(names) else f"{name}{col + 1}"
        count = int(bad[:, col].sum())
        raise DataError(
            f"{name} contains {kind} in column '{label}' (index {col}), first at row {row} "
            f"({count} non-finite value(s) in that column). Remove or interpolate those rows."
        )


def check_consistent_length(**arrays: np.ndarray | None) -> int:
    """Check that all given arrays have the same number of rows; return it."""
    lengths = {k: v.shape[0] for k, v in arrays.items() if v is not None}
    if len(set(lengths.values())) > 1:
        detail = ", ".join(f"{k}: {n}" for k, n in lengths.items())
        raise DataError(f"Found input variables with inconsistent numbers of samples: [{detail}].")
    return next(iter(lengths.values()))


def check_time(t: Any, n_samples: int) -> np.ndarray:
    """Return a strictly increasing float time vector of length ``n_samples``.

    A scalar ``t`` is taken as the sampling interval. Date-times (``datetime64``,
    a pandas ``DatetimeIndex``) become seconds since the first sample, as the
    file readers' date-time columns do; they are never read as raw integers.
    """
    raw = np.asarray(t)
    if raw.dtype.kind == "M":
        if raw.ndim == 0:
            raise DataError("t is one date-time; give the sample times or the interval in seconds.")
        raw = raw.reshape(-1)
        if np.isnat(raw).any():
            row = int(np.flatnonzero(np.isnat(raw))[0])
            raise DataError(f"t has a missing date-time (NaT) at row {row}.")
        t = (raw - raw[0]) / np.timedelta64(1, "s")
    elif raw.dtype.kind == "m":
        t = raw / np.timedelta64(1, "s")
    t_arr = np.asarray(t, dtype=np.float64)
    if t_arr.ndim == 0:
        dt = float(t_arr)
        if not np.isfinite(dt) or dt <= 0:
            raise DataError(f"The sampling interval t must be a positive number, got {dt}.")
        return np.arange(n_samples) * dt
    t_arr = t_arr.reshape(-1)
    if t_arr.shape[0] != n_samples:
        raise DataError(
            f"Found input variables with inconsistent numbers of samples: "
            f"[x: {n_samples}, t: {t_arr.shape[0]}]."
        )
    check_finite(t_arr.reshape(-1, 1), "t", ["t"])
    steps = np.diff(t_arr)
    if steps.size and not np.all(steps > 0):
        row = int(np.argmax(steps <= 0)) + 1
        what = "repeated" if steps[row - 1] == 0 else "decreasing"
        raise DataError(
            f"t must be strictly increasing, but it is {what} at row {row} "
            f"(t[{row - 1}] = {t_arr[row - 1]!r}, t[{row}] = {t_arr[row]!r})."
        )
    warn_irregular_time(steps)
    return t_arr


def warn_irregular_time(steps: np.ndarray, name: str = "t") -> None:
    """Warn (`SamplingWarning`) when time steps vary by more than 1 %.

    Steps that take only a few distinct values are called quantised (time
    stamps rounded to a coarse clock); others non-uniform. Neither is refused:
    the derivative estimators take uneven grids.
    """
    if steps.size < 2:
        return
    med = float(np.median(steps))
    lo, hi = float(steps.min()), float(steps.max())
    if hi - lo <= 0.01 * med:
        return
    values = np.unique(np.round(steps / (hi * 1e-9)) * (hi * 1e-9))
    if values.size <= 4:
        shown = ", ".join(f"{v:.6g}" for v in values)
        warnings.warn(
            f"{name} looks quantised: its steps take only the values {shown} (median {med:.6g}); "
            f"time stamps rounded to a coarse clock? If the sampling is uniform, give the "
            f"sampling interval instead of the time column.",
            SamplingWarning,
            stacklevel=3,
        )
    else:
        row = int(np.argmax(np.abs(steps - med))) + 1
        warnings.warn(
            f"{name} is not uniformly sampled: steps from {lo:.6g} to {hi:.6g} (median {med:.6g}; "
            f"furthest at row {row}).",
            SamplingWarning,
            stacklevel=3,
        )


def check_is_fitted(estimator: Any, attribute: str = "coef_") -> None:
    """Raise `NotFittedError` unless ``estimator`` has ``attribute``."""
    if not hasattr(estimator, attribute):
        raise NotFittedError(
            f"This {type(estimator).__name__} instance is not fitted yet. "
            f"Call 'fit' with appropriate arguments before using this estimator."
        )


def as_list(a: Any) -> list[Any] | None:
    """``None`` stays ``None``; a list or tuple of trajectories stays a list; else ``[a]``."""
    if a is None:
        return None
    if isinstance(a, list | tuple):
        return list(a)
    return [a]


def positive_int(value: Any, name: str, minimum: int = 1) -> int:
    """``value`` as an int of at least ``minimum``; floats, strings and booleans refused.

    Examples
    --------
    >>> positive_int(-1, "chunk_size")
    Traceback (most recent call last):
    ...
    taylorid.exceptions.DataError: chunk_size must be an integer of at least 1, got -1.
    """
    ok = isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)
    if not ok or value < minimum:
        raise DataError(f"{name} must be an integer of at least {minimum}, got {value!r}.")
    return int(value)
