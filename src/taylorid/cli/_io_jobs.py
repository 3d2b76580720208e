"""Input-output model jobs on data files: what ``taylorid fit/simulate/validate`` run.

Each function reads the named columns of a data file, calls the library and
returns values; the command line only parses its arguments and prints.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import DataError
from ..files._readers import Table, peek_header, read_table
from ..files._safe import save_figure
from ..latent._model import TaylorIOModel
from ..reporting._compare import Comparison, compare
from ..reporting._html import output_figure
from ..reporting._report import write_io_report
from ..reporting._validation import ValidationReport, validate_outputs
from ..utils._optional import pyplot

__all__ = [
    "compare_io_files",
    "fit_io_file",
    "io_columns",
    "predict_io_file",
    "simulate_io_file",
    "validate_io_file",
]


def io_columns(
    tab: Table, inputs: Sequence[str], outputs: Sequence[str], time: str | None
) -> tuple[np.ndarray, np.ndarray | None, list[str], list[str], float | None]:
    """Inputs (K, m), outputs (K, p) or None, their names, and the sample time of ``time``.

    Columns are resolved once: a column named twice (``--input y --output y``, or
    ``--output y,y``) is refused, naming it and the file. The time column must
    increase and be uniform: a spread of more than 1 % between the sample
    intervals is refused (the models are sampled-data models).
    """
    data = tab.path
    wanted = [*inputs, *outputs] + ([time] if time is not None else [])
    idx = [tab.column_index(c) for c in wanted]
    roles = ["input"] * len(inputs) + ["output"] * len(outputs) + ["time"]
    for k, i in enumerate(idx):
        if i in idx[:k]:
            first = idx.index(i)
            raise DataError(
                f"{data.name}: column {tab.names[i] or i!r} is given twice (as {roles[first]} "
                f"and as {roles[k]}); each column can play one part."
            )
    u, u_names = tab.columns(list(inputs)) if inputs else (np.zeros((tab.data.shape[0], 0)), [])
    y, y_names = tab.columns(list(outputs)) if outputs else (None, [])
    dt = None
    if time is not None:
        t = tab.columns([time])[0][:, 0]
        if len(t) < 2:
            raise DataError(f"{data.name}: the time column {time!r} has fewer than 2 samples.")
        steps = np.diff(t)
        if np.any(steps <= 0):
            row = int(np.argmax(steps <= 0)) + 1
            what = "repeats" if steps[row - 1] == 0 else "decreases"
            raise DataError(
                f"{data.name}: the time column {time!r} {what} at row {row + 1} "
                f"({t[row - 1]:.6g} then {t[row]:.6g}); it must increase."
            )
        dt = float(np.median(steps))
        if np.max(np.abs(steps - dt)) > 0.01 * dt:
            bad = int(np.argmax(np.abs(steps - dt))) + 1
            raise DataError(
                f"{data.name}: the time column {time!r} is not uniformly sampled (median step "
                f"{dt:.6g}, row {bad + 1} steps by {steps[bad - 1]:.6g}); resample the log first."
            )
    return u, y, u_names, y_names, dt


#: What ``fit`` says of an input-output record given neither --dt nor --time.
NO_SAMPLE_TIME = (
    "no --dt and no --time column: the record is taken as sampled every 1 time unit, so the "
    "model's sample time is 1 and its frequencies are in cycles per sample; give --dt for "
    "seconds and Hz."
)


def fit_io_file(
    data: Path,
    inputs: Sequence[str],
    outputs: Sequence[str],
    *,
    time_column: str | None = None,
    dt: float | None = None,
    client: Any = None,
    progress: Any = None,
    **params: Any,
) -> tuple[TaylorIOModel, list[str], str]:
    """Fit a `TaylorIOModel` to columns of a data file; also return the warnings raised and
    the file's SHA-256 (taken on the bytes the columns were read from: the file is read once).

    ``params`` are the estimator's parameters; with a ``dask.distributed`` ``client``
    (`connect_scheduler`), the columns go in as Dask arrays, so that the fit's windows
    run on its workers. ``progress`` gets the fit's events (`TaylorIOModel.fit`).
    """
    if not outputs:
        raise DataError("an input-output fit needs --output columns (and --input columns).")
    if time_column is not None and dt is not None:
        raise DataError("give --time or --dt, not both.")
    tab = _read(data, [*inputs, *outputs, *([time_column] if time_column else [])])
    u, y, u_names, y_names, dt_t = io_columns(tab, inputs, outputs, time_column)
    if client is not None:
        import dask.array as da

        u, y = da.from_array(u), da.from_array(y)
    model = TaylorIOModel(**params)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model.fit(
            u,
            y,
            dt=dt if dt is not None else dt_t,
            input_names=u_names,
            output_names=y_names,
            progress=progress,
        )
    said = _unique(str(w.message) for w in caught)
    if dt is None and dt_t is None:
        said.insert(0, NO_SAMPLE_TIME)
    return model, said, tab.digest()


def _read(data: Path, wanted: Sequence[str]) -> Table:
    """The data file's table; a column it lacks is said from its header, before parsing."""
    peek = peek_header(data)
    if peek is not None:
        peek.check_columns(wanted)
    return read_table(data)


def _measured(
    model: TaylorIOModel, data: Path, inputs: Sequence[str], outputs: Sequence[str]
) -> tuple[np.ndarray, np.ndarray]:
    """The inputs and measured outputs of a file, by the given or the model's column names."""
    cols_u, cols_y = list(inputs) or model.input_names_, list(outputs) or model.output_names_
    u, y, _, _, _ = io_columns(_read(data, [*cols_u, *cols_y]), cols_u, cols_y, None)
    return u, y


def connect_scheduler(address: str) -> Any:
    """A ``dask.distributed`` client of the scheduler at ``address`` (``tcp://host:8786``),
    made as the current one; one line naming the address when it cannot be reached."""
    try:
        from distributed import Client
    except ImportError:
        raise DataError(
            "--scheduler needs dask.distributed: pip install 'taylorid[dask]'."
        ) from None
    try:
        return Client(address, timeout=10, set_as_default=True)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DataError(
            f"--scheduler {address!r}: cannot reach a Dask scheduler ({reason})."
        ) from None


def _unique(messages: Any) -> list[str]:
    """Messages in order, each once (a warning raised per window is said once)."""
    return list(dict.fromkeys(messages))


def _init_window(model: TaylorIOModel, init_window: int | None) -> int:
    w = model.min_init_window if init_window is None else int(init_window)
    if w < model.min_init_window:
        raise DataError(
            f"--init-window {w} is too short for this model: it needs at least "
            f"{model.min_init_window} samples to estimate its initial state."
        )
    return w


def simulate_io_file(
    model: TaylorIOModel,
    data: Path,
    *,
    inputs: Sequence[str] = (),
    outputs: Sequence[str] = (),
    init_window: int | None = None,
) -> tuple[list[str], np.ndarray, bool, str]:
    """Simulated outputs for a data file's inputs: column names, array (K, p), success, message.

    The initial state comes from the first ``init_window`` samples of the
    file's output columns when the file has them, else the model starts at rest.
    """
    inputs = list(inputs) or model.input_names_
    tab = _read(data, [*inputs, *outputs])
    if outputs:  # named on the command line: each must be there
        given = list(outputs)
    else:  # the model's own output names: all there (the init window), or none (at rest)
        given = [nm for nm in model.output_names_ if nm in tab.names]
        if given and len(given) < model.n_outputs_:
            missing = [nm for nm in model.output_names_ if nm not in tab.names]
            raise DataError(
                f"{data.name} has the output column(s) {given} but not {missing}; give every "
                "output (--output COL...) or none (the model then starts at rest)."
            )
        if not given and init_window:
            raise DataError(
                f"{data.name} has no column named {model.output_names_[0]!r}: --init-window "
                "needs the measured outputs (or give --output COL)."
            )
    if given and len(given) != model.n_outputs_:
        raise DataError(
            f"--output names {len(given)} column(s); the model has {model.n_outputs_} outputs."
        )
    u, y, _, _, _ = io_columns(tab, inputs, given, None)
    if y is not None:
        sim = model.simulate(u, y=y, init_window=_init_window(model, init_window))
    else:
        sim = model.simulate(u)
    return list(model.output_names_), sim.y, sim.success, sim.message


def predict_io_file(
    model: TaylorIOModel,
    data: Path,
    horizon: int,
    *,
    inputs: Sequence[str] = (),
    outputs: Sequence[str] = (),
    init_window: int | None = None,
) -> tuple[list[str], np.ndarray]:
    """Outputs predicted ``horizon`` samples ahead from a data file's measured past."""
    u, y = _measured(model, data, inputs, outputs)
    w = None if init_window is None else _init_window(model, init_window)
    return list(model.output_names_), model.predict(u, y, init_window=w, horizon=horizon)


def validate_io_file(
    model: TaylorIOModel,
    data: Path,
    *,
    inputs: Sequence[str] = (),
    outputs: Sequence[str] = (),
    init_window: int | None = None,
    plot: Path | None = None,
    report: Path | None = None,
    title: str = "taylorid validation report",
    protect: Sequence[Path] = (),
) -> ValidationReport:
    """Free-run and k-step figures per output after the init window (`validate_outputs`).

    With ``report``, the HTML report (`write_io_report`); with ``plot``, its first
    figure (measured against simulated outputs) in the format of the suffix.
    ``protect`` are files no output may overwrite.
    """
    u, y = _measured(model, data, inputs, outputs)
    w = _init_window(model, init_window)
    rep = validate_outputs(model, u, y, init_window=w)
    if report is not None:
        write_io_report(report, model, u, y, w, title=title, inputs=protect)
    if plot is not None:
        _figure_file(output_figure(model, u, y, w, rep.simulation), plot, protect)
    return rep


def compare_io_files(
    models: Sequence[TaylorIOModel],
    labels: Sequence[str],
    data: Path,
    *,
    inputs: Sequence[str] = (),
    outputs: Sequence[str] = (),
    init_window: int | None = None,
    plot: Path | None = None,
    report: Path | None = None,
    title: str = "taylorid comparison",
    protect: Sequence[Path] = (),
) -> Comparison:
    """Several models' free runs on one data file (`taylorid.compare`), the first one's
    columns read; with ``report`` the first model's report with the others beside it."""
    u, y = _measured(models[0], data, inputs, outputs)
    w = None if init_window is None else max(_init_window(m, init_window) for m in models)
    cmp = compare((u, y), *models, labels=list(labels), init_window=w, linear=True)
    if report is not None:
        write_io_report(
            report,
            models[0],
            u,
            y,
            cmp.init_window,
            title=title,
            inputs=protect,
            others=models[1:],
            labels=list(labels[1:]),
        )
    if plot is not None:
        _figure_file(cmp.figure(), plot, protect)
    return cmp


def _figure_file(fig: Any, plot: Path, protect: Sequence[Path]) -> None:
    """``fig`` saved to ``plot`` (its format from the suffix), then closed."""
    save_figure(fig, plot, inputs=protect)
    pyplot().close(fig)
