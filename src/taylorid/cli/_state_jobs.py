"""Measured-state model jobs on data files: what ``taylorid fit --state ...`` runs.

`fit_state_file` reads the named columns, decides whether to stream (a
Parquet log with measured derivatives and plain least squares is fitted row
group by row group, never loaded whole), builds the solver from the
registry, and fits; the command line only parses its arguments and prints.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..basis._library import n_features
from ..exceptions import DataError
from ..files._readers import parquet_chunks, peek_header, read_table
from ..solvers._solvers import get_solver
from ..state._model import TaylorModel

__all__ = ["StateFit", "fit_state_file", "solver_from_options"]

_SELECT = {"dopt": "d_optimal", "contiguous": "contiguous", "random": "random"}


@dataclass
class StateFit:
    """A fitted model with the columns it used, what was streamed, and the warnings raised."""

    model: TaylorModel
    columns: dict[str, Any]
    streamed: bool
    warnings: list[str] = field(default_factory=list)
    sha256: str | None = None  # the data file's, from the bytes it was read from


def solver_from_options(
    name: str,
    *,
    alpha: float = 0.0,
    threshold: float = 0.01,
    select: str = "dopt",
    start: int = 0,
    spacing: int = 1,
    seed: int | None = None,
) -> Any:
    """The registry solver ``name`` with the command line's options that apply to it."""
    if select not in _SELECT:
        raise ValueError(f"--select must be dopt, contiguous or random; got {select!r}.")
    params: dict[str, dict[str, Any]] = {
        "lstsq": {},
        "exact": {"selection": _SELECT[select], "start": start, "spacing": spacing, "seed": seed},
        "ridge": {"alpha": alpha or 1e-6},
        "stlsq": {"threshold": threshold, "alpha": alpha},
    }
    if name not in params:
        raise ValueError(f"--solver must be lstsq, exact, ridge or stlsq; got {name!r}.")
    return get_solver(name, **params[name])


def _check_rows(rows: int, data: Path, model: TaylorModel, n_vars: int) -> None:
    """Refuse a file with fewer rows than the model has coefficients per equation, from
    its line count, before it is parsed (and differentiated)."""
    terms = len(model.extra_terms or ())
    need = n_features(n_vars, model.degrees, include_bias=model.include_bias) + terms
    if rows < need:
        raise DataError(
            f"Too few samples: {data.name} has {rows} rows for L = {need} unknown coefficients "
            f"per equation ({n_vars} states and inputs, degrees {tuple(model.degrees)}). At least "
            f"{need} are needed (more for least squares); use fewer degrees or more data."
        )


def fit_state_file(
    data: Path,
    model: TaylorModel,
    states: Sequence[str],
    inputs: Sequence[str] = (),
    outputs: Sequence[str] = (),
    state_dot: Sequence[str] = (),
    *,
    time: str | None = None,
    dt: float | None = None,
) -> StateFit:
    """Fit ``model`` to the columns of ``data``; stream a Parquet log when that is possible."""
    if time is not None and dt is not None:
        raise ValueError("give --time or --dt, not both.")
    columns = {"states": list(states), "inputs": list(inputs), "outputs": list(outputs)}
    columns["time"] = time
    plain = model.solver in (None, "lstsq") and not model.extra_terms
    plain = plain and model.time == "continuous" and model.formulation == "derivative"
    if data.suffix.lower() == ".parquet" and state_dot and plain:
        model.fit_stream(
            parquet_chunks(data, states, inputs, state_dot, outputs),
            state_names=list(states),
            input_names=list(inputs),
            output_names=list(outputs),
        )
        return StateFit(model, columns, streamed=True)
    peek = peek_header(data)
    if peek is not None:  # what the header and the line count decide, before parsing
        peek.check_columns([*states, *inputs, *outputs, *state_dot, *([time] if time else [])])
        _check_rows(peek.rows, data, model, len(states) + len(inputs))
    tab = read_table(data)
    x, s_names = tab.columns(states)
    u, i_names = tab.columns(inputs) if inputs else (None, [])
    y, o_names = tab.columns(outputs) if outputs else (None, [])
    xd = tab.columns(state_dot)[0] if state_dot else None
    t: Any = tab.columns([time])[0][:, 0] if time is not None else dt
    if t is None and xd is None and model.time == "continuous":
        raise ValueError(
            "give --time COL or --dt SECONDS (or --state-dot columns) "
            "so that derivatives can be estimated."
        )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model.fit(
            x, u, x_dot=xd, t=t, y=y, state_names=s_names, input_names=i_names, output_names=o_names
        )
    columns.update(states=s_names, inputs=i_names, outputs=o_names)
    caught_messages = [str(w.message) for w in caught]
    return StateFit(model, columns, streamed=False, warnings=caught_messages, sha256=tab.digest())
