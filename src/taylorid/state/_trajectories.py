"""Experiments as checked trajectories: states, inputs, outputs, times, derivatives.

`collect` turns what a user passes to ``fit`` (arrays, DataFrames, or lists
of them for several experiments) into `taylorid.dynamics.Record` objects and resolves the
state, input and output names.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..exceptions import DataError
from ..simulation._record import Record
from ..utils._validation import (
    as_2d,
    as_list,
    check_consistent_length,
    check_time,
    column_names,
)

__all__ = ["collect", "state_input_point", "state_input_rows"]


def collect(
    x: Any,
    u: Any,
    x_dot: Any,
    t: Any,
    y: Any,
    state_names: Sequence[str] | None,
    input_names: Sequence[str] | None,
    output_names: Sequence[str] | None,
) -> tuple[list[Record], tuple[list[str], list[str], list[str]]]:
    """Check and pair up one or several experiments; resolve the names.

    ``x`` (and with it ``u``, ``x_dot``, ``t``, ``y``) is one array or a list
    of experiments, whose ends are never joined. Names default to DataFrame
    column names, then ``x1..``, ``u1..``, ``y1..``.
    """
    xs = as_list(x)
    n_traj = len(xs)
    lists = {}
    for name, val in (("u", u), ("x_dot", x_dot), ("t", t), ("y", y)):
        if val is None:
            lists[name] = [None] * n_traj
        elif isinstance(x, list | tuple):
            if not isinstance(val, list | tuple) and name == "t" and np.ndim(val) == 0:
                lists[name] = [val] * n_traj
            elif not isinstance(val, list | tuple) or len(val) != n_traj:
                raise DataError(
                    f"x is a list of {n_traj} experiments, so {name} must be a list of "
                    f"{n_traj} as well."
                )
            else:
                lists[name] = list(val)
        else:
            lists[name] = [val]
    s_names = list(state_names) if state_names else column_names(xs[0])
    i_names = list(input_names) if input_names else column_names(lists["u"][0])
    o_names = list(output_names) if output_names else column_names(lists["y"][0])
    trajs = []
    n_cols = None
    for k in range(n_traj):
        X = as_2d(xs[k], "x", names=s_names, min_columns=1)
        if n_cols is not None and X.shape[1] != n_cols:
            raise DataError(f"Experiment {k} has {X.shape[1]} states, expected {n_cols}.")
        n_cols = X.shape[1]
        U = (
            None
            if lists["u"][k] is None
            else as_2d(lists["u"][k], "u", allow_1d=True, names=i_names)
        )
        Y = (
            None
            if lists["y"][k] is None
            else as_2d(lists["y"][k], "y", allow_1d=True, names=o_names, min_columns=1)
        )
        XD = None
        if lists["x_dot"][k] is not None:
            XD = as_2d(lists["x_dot"][k], "x_dot", allow_1d=X.shape[1] == 1, names=s_names)
            if XD.shape[1] != X.shape[1]:
                raise DataError(f"x_dot has {XD.shape[1]} columns, x has {X.shape[1]}.")
        check_consistent_length(x=X, u=U, x_dot=XD, y=Y)
        T = None if lists["t"][k] is None else check_time(lists["t"][k], X.shape[0])
        name = f"experiment {k}" if n_traj > 1 else ""
        trajs.append(Record(u=U, y=Y, x=X, x_dot=XD, t=T, name=name))
    n = trajs[0].x.shape[1]
    m = 0 if trajs[0].u is None else trajs[0].u.shape[1]
    q = 0 if trajs[0].y is None else trajs[0].y.shape[1]
    for k, tr in enumerate(trajs):
        mk = 0 if tr.u is None else tr.u.shape[1]
        qk = 0 if tr.y is None else tr.y.shape[1]
        if (mk, qk) != (m, q):
            raise DataError(
                f"Experiment {k} has {mk} inputs and {qk} outputs, expected {m} and {q}."
            )
    s_names = s_names or [f"x{i + 1}" for i in range(n)]
    i_names = i_names or [f"u{i + 1}" for i in range(m)]
    o_names = o_names or [f"y{i + 1}" for i in range(q)]
    for what, nm, cnt in (("state", s_names, n), ("input", i_names, m), ("output", o_names, q)):
        if len(nm) != cnt:
            raise DataError(f"Expected {cnt} {what} names, got {len(nm)}: {nm}.")
    all_names = s_names + i_names
    if len(set(all_names)) != len(all_names):
        raise DataError(f"State and input names must be distinct, got {all_names}.")
    return trajs, (s_names, i_names, o_names)


def state_input_rows(
    x: Any, u: Any, state_names: Sequence[str], input_names: Sequence[str]
) -> np.ndarray:
    """``[x, u]`` rows for a model with these states and inputs, both checked."""
    n, m = len(state_names), len(input_names)
    X = as_2d(x, "x", names=state_names, min_columns=1)
    if X.shape[1] != n:
        raise DataError(f"Expected {n} states in x, got {X.shape[1]}.")
    if not _wants_inputs(u, m):
        return X
    U = as_2d(u, "u", allow_1d=True, names=input_names)
    if U.shape[1] != m:
        raise DataError(f"Expected {m} inputs in u, got {U.shape[1]}.")
    check_consistent_length(x=X, u=U)
    return np.hstack([X, U])


def state_input_point(x: np.ndarray, u: Any, n: int, m: int) -> np.ndarray:
    """``[x, u]`` for one state vector, both checked (no NaN from a missing input)."""
    if x.shape != (n,):
        raise DataError(f"x must be one state vector of {n} values; got {x.shape}.")
    if not _wants_inputs(u, m):
        return x
    u_arr = np.atleast_1d(np.asarray(u, dtype=np.float64))
    if u_arr.shape != (m,):
        raise DataError(f"u must hold {m} input value(s), got {u_arr.shape}.")
    return np.concatenate([x, u_arr])


def _wants_inputs(u: Any, m: int) -> bool:
    """Whether a model with ``m`` inputs takes ``u``; refuses a missing or a spurious one."""
    if m == 0:
        if u is not None and np.size(u):
            raise DataError("This model was fitted without inputs, but u was given.")
        return False
    if u is None:
        raise DataError(f"This model has {m} input(s); pass u.")
    return True
