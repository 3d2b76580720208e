"""Input-output records: arrays, lists of arrays, or `nonlinear_benchmarks` data objects.

`as_records` turns what a user passes to `TaylorIOModel` into checked
``(u (K, m), y (K, p))`` pairs, with the sample time and each record's
state-initialisation window when the objects carry them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validation import as_2d
from .exceptions import DataError

__all__ = ["IOSimulation", "as_records", "is_io_data"]


@dataclass
class IOSimulation:
    """A free-run simulation: ``t`` (K,), states ``x`` (K, n), outputs ``y`` (K, p)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    success: bool
    message: str


def is_io_data(a: Any) -> bool:
    """A `nonlinear_benchmarks.Input_output_data` or anything shaped like one."""
    return hasattr(a, "u") and hasattr(a, "y") and not isinstance(a, np.ndarray)


def as_records(
    u: Any, y: Any = None, dt: float | None = None
) -> tuple[list[tuple[np.ndarray, np.ndarray]], float | None, list[int | None]]:
    """Records ``[(u (K, m), y (K, p)), ...]``, the sample time and each record's init window.

    Accepts arrays, lists of arrays, and `nonlinear_benchmarks`
    ``Input_output_data`` objects (or lists of them), whose
    ``sampling_time`` and ``state_initialization_window_length`` are used.
    """
    if is_io_data(u) or (isinstance(u, list | tuple) and u and all(is_io_data(a) for a in u)):
        objs = [u] if is_io_data(u) else list(u)
        if y is not None:
            raise DataError("Give y inside the Input_output_data objects, not as well as them.")
        ts = {getattr(o, "sampling_time", None) for o in objs}
        if len(ts) > 1:
            raise DataError(f"The records have different sampling times: {sorted(map(str, ts))}.")
        dt_obj = ts.pop()
        if dt is None and dt_obj is not None:
            dt = float(dt_obj)
        pairs = [(o.u, o.y) for o in objs]
        inits = [getattr(o, "state_initialization_window_length", None) for o in objs]
    else:
        if y is None:
            raise DataError("TaylorIOModel needs the outputs y as well as the inputs u.")
        many = isinstance(u, list | tuple) and len(u) > 0 and np.ndim(u[0]) >= 1
        if many != (isinstance(y, list | tuple) and len(y) > 0 and np.ndim(y[0]) >= 1):
            raise DataError("Give u and y both as arrays, or both as lists of records.")
        pairs = list(zip(u, y, strict=False)) if many else [(u, y)]
        if many and len(u) != len(y):
            raise DataError(f"{len(u)} input records but {len(y)} output records.")
        inits = [None] * len(pairs)
    records = []
    for r, (uu, yy) in enumerate(pairs):
        where = f" (record {r})" if len(pairs) > 1 else ""
        U = as_2d(uu, "u" + where, allow_1d=True)
        Y = as_2d(yy, "y" + where, allow_1d=True)
        if len(U) != len(Y):
            raise DataError(
                f"Inputs and outputs have different lengths{where}: u has {len(U)} samples, "
                f"y has {len(Y)}."
            )
        records.append((U, Y))
    m, p = records[0][0].shape[1], records[0][1].shape[1]
    for r, (U, Y) in enumerate(records):
        if U.shape[1] != m or Y.shape[1] != p:
            raise DataError(
                f"Record {r} has {U.shape[1]} inputs and {Y.shape[1]} outputs; record 0 has "
                f"{m} and {p}."
            )
    if dt is not None and not (np.isfinite(dt) and dt > 0):
        raise DataError(f"The sample time dt must be a positive number, got {dt!r}.")
    return records, dt, inits
