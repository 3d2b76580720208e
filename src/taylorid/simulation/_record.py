"""One data record and one simulation result, for both estimators.

`Record` is one experiment: inputs ``u``, outputs ``y``, measured states ``x``
and derivatives ``x_dot`` where there are any, the time axis ``t`` or the
sample time ``dt``, and the state-initialisation window a protocol prescribes.
`Record.from_data` reads what users hand over: arrays, pandas frames (columns by
name) and `nonlinear_benchmarks` ``Input_output_data`` objects, checked.
`as_records` turns an input-output estimator's arguments into records.

`Simulation` is what every simulation returns (`SimulationResult` is the same
class): times, states, outputs, inputs, whether the whole span was simulated and
why not.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import DataError
from ..utils._validation import as_2d, column_names, shown_names

__all__ = ["IOSimulation", "Record", "Simulation", "SimulationResult", "as_records", "is_io_data"]


@dataclass
class Simulation:
    """What a simulation returns (like python-control's ``TimeResponseData``).

    Attributes
    ----------
    t : ndarray (K,)
        Times reached (``K <= len(t)`` requested when the run stopped early).
    x : ndarray (K, n)
        States at those times.
    y : ndarray (K, q) or None
        Outputs, where the model has an output equation.
    u : ndarray (K, m) or None
        Inputs at those times.
    success : bool
        Whether the whole requested span was simulated, bounded and finite.
    message : str
        Why it stopped, or that it reached the end.
    nfev : int
        Right-hand-side evaluations.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray | None = None
    u: np.ndarray | None = None
    success: bool = True
    message: str = "The simulation reached the end of the time span."
    nfev: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    def __repr__(self) -> str:
        return (
            f"Simulation(n_steps={len(self.t)}, n_states={self.x.shape[1]}, "
            f"success={self.success}, message={self.message!r})"
        )


#: The measured-state estimator's name for `Simulation` (one class).
SimulationResult = Simulation
#: The input-output estimator's former result type: the same class.
IOSimulation = Simulation


@dataclass(frozen=True)
class Record:
    """One experiment, as both estimators read it.

    Parameters
    ----------
    u : ndarray (K, m) or None
        Inputs (``None``: an autonomous system).
    y : ndarray (K, p) or None
        Measured outputs.
    x : ndarray (K, n) or None
        Measured states (the measured-state estimator's data).
    x_dot : ndarray (K, n) or None
        Measured state derivatives.
    t : ndarray (K,) or None
        Sample times.
    dt : float or None
        Sample time, for uniformly sampled records without ``t``.
    init_window : int or None
        Samples at the start that a protocol reserves for estimating the initial state.
    name : str
        For messages.
    span : slice or None
        Inside a fit, a piece of a record: where it lies in that record (``x`` then holds
        the states the piece's windows start from: smoothed states or lag windows).
    source : int
        Which of the fit's records the piece comes from.
    input_names, output_names : tuple of str or None
        The columns' names where the record came from a frame: every later message
        (and the fitted model, unless names are given) uses them.

    Examples
    --------
    >>> r = Record.from_data(np.zeros((5, 1)), np.ones(5), dt=0.1)
    >>> r.u.shape, r.y.shape, r.dt, r.n_samples
    ((5, 1), (5, 1), 0.1, 5)
    """

    u: np.ndarray | None = None
    y: np.ndarray | None = None
    x: np.ndarray | None = None
    x_dot: np.ndarray | None = None
    t: np.ndarray | None = None
    dt: float | None = None
    init_window: int | None = None
    name: str = ""
    span: slice | None = None
    source: int = 0
    input_names: tuple[str, ...] | None = None
    output_names: tuple[str, ...] | None = None

    @property
    def n_samples(self) -> int:
        for a in (self.u, self.y, self.x):
            if a is not None:
                return int(a.shape[0])
        return 0

    @property
    def z(self) -> np.ndarray:
        """``[x, u]``, the basis variables of a measured-state model."""
        if self.x is None:
            raise DataError(f"Record {self.name or ''} has no measured states.".replace("  ", " "))
        return self.x if self.u is None else np.hstack([self.x, self.u])

    @classmethod
    def from_data(
        cls,
        u: Any,
        y: Any = None,
        *,
        dt: float | None = None,
        inputs: Sequence[str] | None = None,
        outputs: Sequence[str] | None = None,
        name: str = "",
        names: tuple[Sequence[str] | None, Sequence[str] | None] = (None, None),
    ) -> Record:
        """A checked input-output record from arrays, a DataFrame, or ``Input_output_data``.

        A pandas DataFrame ``u`` with ``inputs`` and ``outputs`` (column names)
        gives both from its columns; an ``Input_output_data`` object (from
        `nonlinear_benchmarks`) gives ``u``, ``y``, its sampling time and its
        state-initialisation window. A frame is told by its type before anything
        else, so a frame with columns named ``u`` and ``y`` is a frame. Columns are
        picked by name; a missing or repeated one, and a date-time, time-delta or
        text column, is refused with its name.

        Examples
        --------
        >>> import pandas as pd
        >>> frame = pd.DataFrame({"u": [0.0, 1.0, 0.5], "y": [1.0, 2.0, 0.0]})
        >>> r = Record.from_data(frame, inputs=["u"], outputs=["y"])
        >>> r.u.ravel().tolist(), r.input_names, r.output_names
        ([0.0, 1.0, 0.5], ('u',), ('y',))
        """
        init = None
        if isinstance(u, Record):
            if y is not None:
                raise DataError("Give y inside the Record, not as well as it.")
            dt = check_dt(dt)
            return u if dt is None or u.dt is not None else dataclasses.replace(u, dt=dt)
        if is_frame(u):  # by type first: a frame with columns 'u' and 'y' is still a frame
            if inputs is not None or outputs is not None:
                if y is not None:
                    raise DataError("With inputs=/outputs= the frame u holds y too; give no y.")
                y = None if not outputs else select_columns(u, outputs, "output")
                u = select_columns(u, inputs or (), "input")
        elif inputs is not None or outputs is not None:
            raise DataError("inputs=/outputs= name columns of a DataFrame; u is not one.")
        elif is_io_data(u):
            if y is not None:
                raise DataError("Give y inside the Input_output_data object, not as well as it.")
            obj = u
            u, y = obj.u, obj.y
            ts = getattr(obj, "sampling_time", None)
            if dt is None and ts is not None:
                dt = ts
            init = getattr(obj, "state_initialization_window_length", None)
            name = name or str(getattr(obj, "name", "") or "")
        where = f" ({name})" if name else ""
        u_names = column_names(u) or _fit(names[0], u)
        y_names = None if y is None else column_names(y) or _fit(names[1], y)
        U = as_2d(u, "u" + where, allow_1d=True, names=u_names)
        Y = (
            None
            if y is None
            else as_2d(y, "y" + where, allow_1d=True, names=y_names, min_columns=1)
        )
        if Y is not None and len(U) != len(Y):
            raise DataError(
                f"Inputs and outputs have different lengths{where}: u has {len(U)} samples, "
                f"y has {len(Y)}."
            )
        return cls(
            u=U,
            y=Y,
            dt=check_dt(dt),
            init_window=init,
            name=name,
            input_names=_names_of(u, U),
            output_names=None if Y is None else _names_of(y, Y),
        )


def select_columns(frame: Any, want: Sequence[Any], what: str) -> Any:
    """The columns ``want`` of ``frame``, by name: a missing or repeated one is refused.

    A name given twice, or one that names two columns of the frame, is one line, not
    several columns.
    """
    if isinstance(want, str):
        want = [want]
    labels = list(frame.columns)
    text = [str(c) for c in labels]
    seen: set[str] = set()
    positions = []
    for w in want:
        key = str(w)
        if key in seen:
            raise DataError(f"The {what} column {key!r} is named twice.")
        seen.add(key)
        hits = [i for i, c in enumerate(labels) if c == w or text[i] == key]
        if not hits:
            raise DataError(
                f"The frame has no {what} column {key!r}; its columns are {shown_names(text)}."
            )
        if len(hits) > 1:
            raise DataError(
                f"The frame has {len(hits)} columns named {key!r} (positions "
                f"{', '.join(map(str, hits))}); rename them so that each {what} is one column."
            )
        positions.append(hits[0])
    if not positions:
        return np.zeros((len(frame), 0))
    return frame.iloc[:, positions]


def _names_of(a: Any, arr: np.ndarray) -> tuple[str, ...] | None:
    """A frame's (or Series') column names, kept on the record for later messages."""
    cols = column_names(a)
    return tuple(cols) if cols is not None and len(cols) == arr.shape[1] else None


def _fit(names: Sequence[str] | None, a: Any) -> list[str] | None:
    """``names`` if they can name the columns of ``a`` (for messages), else None."""
    if names is None:
        return None
    width = 1 if np.ndim(a) < 2 else np.shape(a)[1]
    return list(names) if len(names) == width else None


def check_dt(dt: Any, what: str = "dt") -> float | None:
    """``dt`` as a positive finite float (or None), refused with one line otherwise.

    Examples
    --------
    >>> check_dt(0.5), check_dt(None)
    (0.5, None)
    >>> check_dt("4")
    Traceback (most recent call last):
    ...
    taylorid.exceptions.DataError: The sample time dt must be a positive number, got '4'.
    """
    if dt is None:
        return None
    if isinstance(dt, bool) or not isinstance(dt, int | float | np.integer | np.floating):
        raise DataError(f"The sample time {what} must be a positive number, got {dt!r}.")
    v = float(dt)
    if not (np.isfinite(v) and v > 0):
        raise DataError(f"The sample time {what} must be a positive number, got {dt!r}.")
    return v


def is_frame(a: Any) -> bool:
    """A pandas (or pandas-like) DataFrame: told by its type, never by its column names."""
    return not isinstance(a, np.ndarray) and hasattr(type(a), "columns") and hasattr(a, "iloc")


def is_io_data(a: Any) -> bool:
    """A `nonlinear_benchmarks.Input_output_data` or anything shaped like one (not a frame,
    whose columns ``u`` and ``y`` pandas shows as attributes)."""
    return (
        hasattr(a, "u")
        and hasattr(a, "y")
        and not isinstance(a, np.ndarray)
        and not is_frame(a)
        and getattr(a, "ndim", None) is None
    )


def as_records(
    u: Any,
    y: Any = None,
    dt: Any = None,
    *,
    input_names: Sequence[str] | None = None,
    output_names: Sequence[str] | None = None,
) -> tuple[list[Record], float | None]:
    """Checked input-output records ``[Record, ...]`` and their common sample time.

    Accepts arrays, lists of arrays, `Record` objects, and `nonlinear_benchmarks`
    ``Input_output_data`` objects (or lists of them), whose ``sampling_time`` and
    ``state_initialization_window_length`` are used.
    """
    dt = check_dt(dt)
    one = isinstance(u, Record) or is_io_data(u)
    if one or (isinstance(u, list | tuple) and u and all(_is_record(a) for a in u)):
        objs = [u] if one else list(u)
        if y is not None:
            raise DataError("Give y inside the Input_output_data objects or Records, not as well.")
        records = [Record.from_data(o, dt=dt, name=_nth(r, len(objs))) for r, o in enumerate(objs)]
        times = {rec.dt for rec in records}
        if len(times) > 1:
            raise DataError(
                f"The records have different sampling times: {sorted(map(str, times))}."
            )
        dt = records[0].dt
        for r, rec in enumerate(records):
            if rec.y is None or rec.u is None:
                raise DataError(
                    f"Record {r} has no {'outputs y' if rec.y is None else 'inputs u'}."
                )
    else:
        if y is None:
            raise DataError("TaylorIOModel needs the outputs y as well as the inputs u.")
        many = isinstance(u, list | tuple) and len(u) > 0 and np.ndim(u[0]) >= 1
        if many != (isinstance(y, list | tuple) and len(y) > 0 and np.ndim(y[0]) >= 1):
            raise DataError("Give u and y both as arrays, or both as lists of records.")
        if many and len(u) != len(y):
            raise DataError(f"{len(u)} input records but {len(y)} output records.")
        pairs = list(zip(u, y, strict=True)) if many else [(u, y)]
        records = [
            Record.from_data(
                uu, yy, dt=dt, name=_nth(r, len(pairs)), names=(input_names, output_names)
            )
            for r, (uu, yy) in enumerate(pairs)
        ]
    m, p = records[0].u.shape[1], records[0].y.shape[1]
    for r, rec in enumerate(records):
        if rec.u.shape[1] != m or rec.y.shape[1] != p:
            raise DataError(
                f"Record {r} has {rec.u.shape[1]} inputs and {rec.y.shape[1]} outputs; record 0 "
                f"has {m} and {p}."
            )
    return records, dt


def _is_record(a: Any) -> bool:
    return isinstance(a, Record) or is_io_data(a)


def _nth(r: int, count: int) -> str:
    return f"record {r}" if count > 1 else ""
