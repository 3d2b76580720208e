"""The ``taylorid`` command line.

User errors (bad data, bad options, unreadable files) print one line on
standard error and exit with status 2; no traceback.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from . import __version__
from .exceptions import DataError, ModelFileError

app = typer.Typer(
    name="taylorid",
    help="Identify nonlinear state-space models x' = f(x, u), y = g(x, u) as Taylor polynomials.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

#: Options shared by the commands that run input-output models on data files.
InitWindow = Annotated[
    int | None,
    typer.Option(help="Input-output models: samples of measured output to start from."),
]
MeasuredOutputs = Annotated[
    list[str] | None, typer.Option("--output", "-y", help="Measured output columns.")
]

#: Errors that are the user's to fix: one line on stderr, exit status 2.
USER_ERRORS = (DataError, ModelFileError, ValueError, FileNotFoundError, ImportError, MemoryError)


class _State:
    quiet = False


def printable(text: str) -> str:
    """``text`` without control characters (terminal escapes, bidi overrides), keeping lines.

    Names come from data and model files; printed raw, ``\x1b[...`` would drive the
    user's terminal.
    """
    return "".join(c if c.isprintable() or c in "\n\t" else "?" for c in text)


def _echo(text: str, err: bool = False) -> None:
    typer.echo(printable(text), err=err)


def _say(msg: str) -> None:
    if not _State.quiet and sys.stderr.isatty():
        _echo(msg, err=True)


@contextlib.contextmanager
def _status(msg: str) -> Iterator[None]:
    """A rich spinner on a terminal's standard error; silent otherwise or with --quiet."""
    if _State.quiet or not sys.stderr.isatty():
        yield
        return
    from rich.console import Console

    with Console(stderr=True).status(msg):
        yield


@contextlib.contextmanager
def _progress_bar(title: str) -> Iterator[Any]:
    """A rich progress bar on a terminal's standard error: ``cb(message, done, total)``.

    Yields None (no output at all) with --quiet or when standard error is not a terminal.
    """
    if _State.quiet or not sys.stderr.isatty():
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=True,
    ) as bar:
        task = bar.add_task(title, total=None)

        def update(msg: str, done: int, total: int) -> None:
            bar.update(task, description=msg, completed=done, total=total)

        yield update


def _version(value: bool) -> None:
    if value:
        typer.echo(f"taylorid {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show the version.")
    ] = False,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="No progress output on standard error.")
    ] = False,
) -> None:
    """taylorid: multivariable Taylor-series identification with D-optimal samples."""
    _State.quiet = quiet


def _check_outputs(outputs: list[Path | None], inputs: list[Path]) -> None:
    """Refuse bad output paths before any work: same file as an input, not a regular file..."""
    from .files import check_output_file

    for out in outputs:
        if out is not None:
            check_output_file(out, inputs)


def _split(values: list[str] | None) -> list[str]:
    out: list[str] = []
    for v in values or []:
        out += [p.strip() for p in v.split(",") if p.strip()]
    return out


def _degrees(text: str) -> tuple[int, ...]:
    try:
        degs = tuple(int(p) for p in text.split(",") if p.strip())
    except ValueError:
        raise ValueError(
            f"--degrees takes integers separated by commas, e.g. 1,3; got {text!r}."
        ) from None
    if not degs:
        raise ValueError("--degrees needs at least one degree, e.g. 1,3.")
    return degs


def _terms(specs: list[str], names: list[str]) -> list[Any]:
    from .basis import Term

    out = []
    for spec in specs:
        parts = spec.split(":")
        if len(parts) not in (2, 3):
            raise ValueError(
                f"--term takes KIND:VARIABLE[:SCALE], e.g. tanh:x2:0.01; got {spec!r}."
            )
        kind, var = parts[0], parts[1]
        if var in names:
            idx = names.index(var)
        elif var.isdigit():
            idx = int(var)
        else:
            raise ValueError(
                f"--term {spec!r}: no state or input named {var!r}; names are {names}."
            )
        scale = float(parts[2]) if len(parts) == 3 else 1.0
        out.append(Term(kind, idx, scale))
    return out


def _emit(payload: dict[str, Any], as_json: bool, text: str) -> None:
    if as_json:
        from .modelfile import jsonable

        typer.echo(json.dumps(jsonable(payload), indent=1))  # ASCII: control characters escaped
    else:
        _echo(text)


def _load_columns(
    data: Path, model: Any, states: list[str], inputs: list[str], time: str | None
) -> tuple[Any, np.ndarray, np.ndarray | None, np.ndarray | None]:
    from .io import read_table

    tab = read_table(data)
    prov = getattr(model, "provenance_", {}).get("columns", {})
    states = states or prov.get("states") or model.state_names_
    inputs = inputs or prov.get("inputs") or model.input_names_
    time = time if time is not None else prov.get("time")
    x, _ = tab.columns(states)
    if len(states) != model.n_states_:
        raise DataError(
            f"the model has {model.n_states_} states; {len(states)} --state columns given."
        )
    u = None
    if model.n_inputs_:
        if len(inputs) != model.n_inputs_:
            raise DataError(
                f"the model has {model.n_inputs_} inputs; {len(inputs)} --input columns given."
            )
        u, _ = tab.columns(inputs)
    t = None
    if time is not None:
        t = tab.columns([time])[0][:, 0]
    return tab, x, u, t


# --------------------------------------------------------------------------- fit
@app.command()
def fit(
    data: Annotated[Path, typer.Argument(help="Data file: .csv .tsv .txt .parquet .mat .npz")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Model file to write (JSON).")],
    state: Annotated[
        list[str] | None,
        typer.Option(
            "--state",
            "-x",
            help="State column (name or 0-based index); repeat or comma-separate. Without it, "
            "--output columns make an input-output model with latent states.",
        ),
    ] = None,
    input: Annotated[
        list[str] | None, typer.Option("--input", "-u", help="Input column(s).")
    ] = None,
    time: Annotated[str | None, typer.Option("--time", "-t", help="Time column.")] = None,
    dt: Annotated[
        float | None, typer.Option(help="Sampling interval, if there is no time column.")
    ] = None,
    output: Annotated[
        list[str] | None, typer.Option("--output", "-y", help="Output column(s) for y = g(x, u).")
    ] = None,
    state_dot: Annotated[
        list[str] | None,
        typer.Option("--state-dot", help="Measured derivative columns (skips estimation)."),
    ] = None,
    degrees: Annotated[
        str | None,
        typer.Option(help="Degrees of the Taylor basis, e.g. 1,3 (input-output models: 2,3)."),
    ] = None,
    bias: Annotated[bool, typer.Option("--bias", help="Include the constant term.")] = False,
    term: Annotated[
        list[str] | None,
        typer.Option("--term", help="Extra term KIND:VAR[:SCALE], e.g. sign:x2 or tanh:x2:0.01."),
    ] = None,
    derivative: Annotated[
        str, typer.Option(help="Derivative estimator: auto, fd, savgol, spline, whittaker, kalman.")
    ] = "auto",
    integral: Annotated[
        bool, typer.Option("--integral", help="Integral (weak) form instead of derivatives.")
    ] = False,
    window: Annotated[int, typer.Option(help="Window of the integral form [samples].")] = 20,
    discrete: Annotated[
        bool, typer.Option("--discrete", help="Discrete-time model x[k+1] = f(x[k], u[k]).")
    ] = False,
    solver: Annotated[str, typer.Option(help="lstsq, exact, ridge or stlsq.")] = "lstsq",
    alpha: Annotated[float, typer.Option(help="Ridge / STLSQ regularisation.")] = 0.0,
    threshold: Annotated[float, typer.Option(help="STLSQ relative threshold.")] = 0.01,
    select: Annotated[
        str, typer.Option(help="Samples for --solver exact: dopt, contiguous, random.")
    ] = "dopt",
    start: Annotated[int, typer.Option(help="First sample (0-based) for --select contiguous.")] = 0,
    spacing: Annotated[int, typer.Option(help="Sample spacing for --select contiguous.")] = 1,
    seed: Annotated[int | None, typer.Option(help="Seed for --select random.")] = None,
    states: Annotated[
        str, typer.Option(help="Input-output models: state dimension, or auto.")
    ] = "auto",
    lags: Annotated[
        str | None,
        typer.Option(help="Input-output models: lagged form with NA,NB output and input lags."),
    ] = None,
    continuous: Annotated[
        bool, typer.Option("--continuous", help="Input-output models: continuous time x' = f.")
    ] = False,
    feedthrough: Annotated[
        bool, typer.Option(help="Input-output models: u[k] acts on y[k] directly.")
    ] = True,
    max_iter: Annotated[
        int, typer.Option(help="Input-output models: optimiser iterations per stage.")
    ] = 100,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Fit a model to a data file, save it, print its equations and diagnostics.

    With --state columns: measured states (the paper's method). Without: an
    input-output model with latent states fitted by simulation error.
    Example: taylorid fit log.csv --state th1,th1_dot,th2,th2_dot,Ia --input Vm --time t -o m.json
    Example: taylorid fit est.csv --input u --output y --dt 4 --states 2 -o m.json
    """
    from . import solvers as S
    from .io import parquet_chunks, read_table
    from .model import TaylorModel

    _check_outputs([out], [data])
    s_cols, i_cols, o_cols = _split(state), _split(input), _split(output)
    if not s_cols:
        _fit_io(
            data,
            out,
            i_cols,
            o_cols,
            time,
            dt,
            degrees,
            bias,
            states,
            lags,
            continuous,
            feedthrough,
            max_iter,
            as_json,
        )
        return
    degrees = degrees or "1,3"
    if (
        data.suffix.lower() == ".parquet"
        and state_dot
        and solver == "lstsq"
        and not (term or discrete or integral)
    ):
        # Large logs: stream the row groups through the solver, never load the file whole.
        model = TaylorModel(degrees=_degrees(degrees), include_bias=bias)
        with _status(f"streaming {data.name}"):
            model.fit_stream(
                parquet_chunks(data, s_cols, i_cols, _split(state_dot), o_cols),
                state_names=s_cols,
                input_names=i_cols,
                output_names=o_cols,
            )
        options = {"degrees": degrees, "bias": bias, "streamed": True}
        columns = {"states": s_cols, "inputs": i_cols, "outputs": o_cols, "time": time}
        label = f"lstsq ({model.diagnostics_['path']}, streamed)"
        _save_and_report(model, out, data, columns, options, as_json, label)
        return
    tab = read_table(data)
    x, s_names = tab.columns(s_cols)
    u, i_names = tab.columns(i_cols) if i_cols else (None, [])
    y, o_names = tab.columns(o_cols) if o_cols else (None, [])
    xd = tab.columns(_split(state_dot))[0] if state_dot else None
    if time is not None and dt is not None:
        raise ValueError("give --time or --dt, not both.")
    t: Any = tab.columns([time])[0][:, 0] if time is not None else dt
    if t is None and xd is None and not discrete:
        raise ValueError(
            "give --time COL or --dt SECONDS (or --state-dot columns) "
            "so that derivatives can be estimated."
        )
    sel = {"dopt": "d_optimal", "contiguous": "contiguous", "random": "random"}.get(select)
    if sel is None:
        raise ValueError(f"--select must be dopt, contiguous or random; got {select!r}.")
    if solver == "exact":
        solv: Any = S.ExactSolver(selection=sel, start=start, spacing=spacing, seed=seed)
    elif solver == "ridge":
        solv = S.Ridge(alpha=alpha or 1e-6)
    elif solver == "stlsq":
        solv = S.STLSQ(threshold=threshold, alpha=alpha)
    elif solver == "lstsq":
        solv = S.LeastSquares()
    else:
        raise ValueError(f"--solver must be lstsq, exact, ridge or stlsq; got {solver!r}.")
    model = TaylorModel(
        degrees=_degrees(degrees),
        include_bias=bias,
        extra_terms=_terms(term or [], s_names + i_names) or None,
        solver=solv,
        differentiation=derivative,
        time="discrete" if discrete else "continuous",
        formulation="integral" if integral else "derivative",
        window=window,
    )
    with warnings.catch_warnings(record=True) as caught, _status(f"fitting {len(x)} samples"):
        warnings.simplefilter("always")
        model.fit(
            x, u, x_dot=xd, t=t, y=y, state_names=s_names, input_names=i_names, output_names=o_names
        )
    for w in caught:
        _echo(f"warning: {w.message}", err=True)
    options = {
        "degrees": degrees,
        "bias": bias,
        "term": term,
        "derivative": derivative,
        "integral": integral,
        "window": window,
        "discrete": discrete,
        "solver": solver,
        "alpha": alpha,
        "threshold": threshold,
        "select": select,
        "start": start,
        "spacing": spacing,
        "seed": seed,
        "dt": dt,
    }
    columns = {"states": s_names, "inputs": i_names, "outputs": o_names, "time": time}
    _save_and_report(model, out, data, columns, options, as_json, model.diagnostics_["method"])


def _fit_io(
    data: Path,
    out: Path,
    inputs: list[str],
    outputs: list[str],
    time: str | None,
    dt: float | None,
    degrees: str | None,
    bias: bool,
    states: str,
    lags: str | None,
    continuous: bool,
    feedthrough: bool,
    max_iter: int,
    as_json: bool,
) -> None:
    """``taylorid fit`` for input-output records (no --state): a `TaylorIOModel`."""
    from .iotasks import fit_io_file

    if not outputs:
        raise DataError(
            "give --state columns (measured states) or --output columns (input-output)."
        )
    degs = tuple(d for d in _degrees(degrees or "2,3") if d != 1)  # the linear part is always in
    params: dict[str, Any] = {"degrees": degs, "include_bias": bias, "max_iter": max_iter}
    params["feedthrough"] = feedthrough
    params["time"] = "continuous" if continuous else "discrete"
    if lags is not None:
        na_nb = _degrees(lags)
        if len(na_nb) != 2:
            raise DataError(f"--lags takes NA,NB (two integers), got {lags!r}.")
        params.update(structure="lagged", lags=na_nb)
    elif states != "auto":
        if not states.isdigit() or int(states) < 1:
            raise DataError(f"--states takes a positive integer or auto, got {states!r}.")
        params["n_states"] = int(states)
    with _status(f"fitting {data.name}"):
        model, warned = fit_io_file(data, inputs, outputs, time_column=time, dt=dt, **params)
    for w in warned:
        _echo(f"warning: {w}", err=True)
    columns = {"inputs": model.input_names_, "outputs": model.output_names_, "time": time}
    options = {**params, "dt": dt, "degrees": list(degs)}
    model.save(out, provenance=_provenance(data, columns, options), inputs=[data])
    d = model.diagnostics_
    form = "lagged" if lags is not None else f"{model.n_states_} latent states"
    text = (
        model.equations(precision=4)
        + f"\n\n{form}, {d['n_parameters']} parameters, held-out MSE (scaled) "
        + f"{d['held_out_mse']:.3g}, {d['fit_seconds']:.1f} s"
        + f"\nwrote {out}"
    )
    payload = {"model": str(out), "equations": model.equations().splitlines(), "diagnostics": d}
    _emit(payload, as_json, text)


def _provenance(data: Path, columns: dict[str, Any], options: dict[str, Any]) -> dict[str, Any]:
    """What a model file records of where it came from (the data file, columns, options)."""
    from .files import file_sha256

    return {
        "data_file": data.name,
        "data_sha256": file_sha256(data),
        "columns": columns,
        "options": options,
        "taylorid_version": __version__,
    }


def _save_and_report(
    model: Any,
    out: Path,
    data: Path,
    columns: dict[str, Any],
    options: dict[str, Any],
    as_json: bool,
    label: str,
) -> None:
    """Save a fitted model with its provenance; print its equations and diagnostics."""
    model.save(out, provenance=_provenance(data, columns, options), inputs=[data])
    d = model.diagnostics_
    text = (
        model.equations(precision=4, min_contribution=1e-3)
        + "\n\n"
        + f"{label}: {d['n_samples']} samples, {d['n_features']} terms per equation, "
        f"rank {d['rank']}, cond {d['cond']:.3g}"
        + (f", log10|det A| {d['log10_abs_det']:.1f}" if "log10_abs_det" in d else "")
        + f"\nwrote {out}"
    )
    payload = {"model": str(out), "equations": model.equations().splitlines(), "diagnostics": d}
    _emit(payload, as_json, text)


# ----------------------------------------------------------------------- predict
@app.command()
def predict(
    model_file: Annotated[Path, typer.Argument(metavar="MODEL", help="Model file (JSON).")],
    data: Annotated[Path, typer.Argument(help="Data file with the state and input columns.")],
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="CSV to write (default: standard output).")
    ] = None,
    state: Annotated[
        list[str] | None,
        typer.Option("--state", "-x", help="State columns, if not named as in the model."),
    ] = None,
    input: Annotated[list[str] | None, typer.Option("--input", "-u", help="Input columns.")] = None,
) -> None:
    """Evaluate f(x, u) (and g(x, u)) at every sample of a data file.

    Example: taylorid predict model.json robot.csv -o derivatives.csv
    """
    from .model import TaylorModel

    _check_outputs([out], [model_file, data])
    model = TaylorModel.load(model_file)
    _, x, u, _ = _load_columns(data, model, _split(state), _split(input), None)
    pred = model.predict(x, u)
    suffix = "[k+1]" if model.time == "discrete" else "_dot"
    cols = [pred]
    names = [f"{s}{suffix}" for s in model.state_names_]
    if model.coef_output_ is not None:
        cols.append(model.predict_output(x, u))
        names += [f"{s}_pred" for s in model.output_names_]
    _write_csv(out, names, np.hstack(cols), [model_file, data])


def _write_csv(out: Path | None, names: list[str], data: np.ndarray, inputs: list[Path]) -> None:
    from .files import atomic_write_text

    head = io.StringIO()
    csv.writer(head, lineterminator="\n").writerow(names)  # quoted: a name may hold a comma
    lines = [head.getvalue().rstrip("\n")]
    lines += [",".join(repr(float(v)) for v in row) for row in data]
    text = "\n".join(lines) + "\n"
    if out is None:
        typer.echo(printable(text), nl=False)
    else:
        atomic_write_text(out, text, inputs=inputs)
        _say(f"wrote {out} ({data.shape[0]} rows)")


# ---------------------------------------------------------------------- simulate
@app.command()
def simulate(
    model_file: Annotated[Path, typer.Argument(metavar="MODEL", help="Model file (JSON).")],
    data: Annotated[Path, typer.Argument(help="Data file with the time and input columns.")],
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="CSV to write (default: standard output).")
    ] = None,
    x0: Annotated[
        str | None,
        typer.Option(help="Initial state, comma-separated (default: the data's first row)."),
    ] = None,
    time: Annotated[str | None, typer.Option("--time", "-t", help="Time column.")] = None,
    input: Annotated[list[str] | None, typer.Option("--input", "-u", help="Input columns.")] = None,
    hold: Annotated[
        str, typer.Option(help="Input between samples: cubic, linear or zoh.")
    ] = "cubic",
    init_window: InitWindow = None,
    output: MeasuredOutputs = None,
) -> None:
    """Free-run simulation driven by a data file's inputs.

    Exits with status 1 when the model diverges (what was simulated is still written).
    Input-output models write one column per output, named after it.
    Example: taylorid simulate model.json robot_test2.csv -o sim.csv
    Example: taylorid simulate m.json val.csv --init-window 4 -o sim.csv
    """
    from .io import read_table
    from .iomodel import TaylorIOModel
    from .persistence import load_model

    _check_outputs([out], [model_file, data])
    model = load_model(model_file)
    if isinstance(model, TaylorIOModel):
        from .iotasks import simulate_io_file

        with _status("simulating"):
            names, ysim, ok, msg = simulate_io_file(
                model, data, inputs=_split(input), outputs=_split(output), init_window=init_window
            )
        _write_csv(out, names, ysim, [model_file, data])
        if not ok:
            typer.echo(f"error: simulation diverged: {msg}", err=True)
            raise typer.Exit(1)
        return
    tab = read_table(data)
    prov = getattr(model, "provenance_", {}).get("columns", {})
    time = time if time is not None else prov.get("time")
    if time is None:
        raise DataError("give --time COL: the time column of the data.")
    t = tab.columns([time])[0][:, 0]
    u = None
    if model.n_inputs_:
        cols = _split(input) or prov.get("inputs") or model.input_names_
        u = tab.columns(cols)[0]
    if x0 is not None:
        try:
            x_init = np.array([float(v) for v in x0.split(",")])
        except ValueError:
            raise ValueError(f"--x0 takes numbers separated by commas; got {x0!r}.") from None
    else:
        cols = prov.get("states") or model.state_names_
        x_init = tab.columns(cols)[0][0]
    with warnings.catch_warnings(record=True) as caught, _status("simulating"):
        warnings.simplefilter("always")
        res = model.simulate(x_init, t, u, hold=hold)
    names = [time, *model.state_names_] + [f"{s}_sim" for s in model.output_names_]
    cols = [res.t[:, None], res.x] + ([res.y] if res.y is not None else [])
    _write_csv(out, names, np.hstack(cols), [model_file, data])
    if not res.success:
        typer.echo(
            f"error: simulation stopped early: {res.message} "
            f"({len(res.t)} of {len(t)} samples written)",
            err=True,
        )
        raise typer.Exit(1)
    _ = caught


# ---------------------------------------------------------------------- validate
@app.command()
def validate(
    model_file: Annotated[Path, typer.Argument(metavar="MODEL", help="Model file (JSON).")],
    data: Annotated[Path, typer.Argument(help="Validation data file.")],
    plot: Annotated[
        Path | None, typer.Option(help="PNG of measured against simulated states.")
    ] = None,
    report: Annotated[Path | None, typer.Option(help="Self-contained HTML report.")] = None,
    state: Annotated[list[str] | None, typer.Option("--state", "-x", help="State columns.")] = None,
    input: Annotated[list[str] | None, typer.Option("--input", "-u", help="Input columns.")] = None,
    time: Annotated[str | None, typer.Option("--time", "-t", help="Time column.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
    init_window: InitWindow = None,
    output: MeasuredOutputs = None,
) -> None:
    """One-step and free-run validation figures on a data file.

    Exits with status 1 when the free run diverges (the figures are still printed).

    Input-output models: free-run figures after the init window.
    Example: taylorid validate model.json robot_test2.csv --report report.html
    """
    from .iomodel import TaylorIOModel
    from .persistence import load_model

    _check_outputs([plot, report], [model_file, data])
    model = load_model(model_file)
    if isinstance(model, TaylorIOModel):
        from .iotasks import validate_io_file

        if plot is not None or report is not None:
            raise DataError("--plot and --report are for measured-state models; not yet here.")
        with _status("validating"):
            rows = validate_io_file(
                model, data, inputs=_split(input), outputs=_split(output), init_window=init_window
            )
        lines = ["  output   free-run RMSE   NRMSE    fit %"]
        lines += [
            f"{r['output']:>8} {r['free_run_rmse']:>15.6g} {r['free_run_nrmse']:>7.4f} "
            f"{r['free_run_fit_percent']:>8.2f}"
            for r in rows
        ]
        lines.append(f"(after an init window of {rows[0]['init_window']} samples)")
        _emit({"rows": rows, "success": rows[0]["success"]}, as_json, "\n".join(lines))
        if not all(r["success"] for r in rows):
            raise typer.Exit(1)
        return
    _, x, u, t = _load_columns(data, model, _split(state), _split(input), time)
    if t is None:
        raise DataError("give --time COL: the time column of the data.")
    with warnings.catch_warnings(record=True), _status("validating"):
        warnings.simplefilter("always")
        rep = model.validate(x, u, t)
    with warnings.catch_warnings(record=True):  # overflow of a diverged model: said in the report
        warnings.simplefilter("always")
        _validation_files(model, model_file, data, t, x, u, rep, plot, report)
    payload = {
        "rows": rep.rows,
        "success": rep.simulation.success,
        "message": rep.simulation.message,
    }
    _emit(payload, as_json, str(rep))
    if not rep.simulation.success:
        raise typer.Exit(1)  # the figures above say where the free run stopped


def _validation_files(
    model: Any,
    model_file: Path,
    data: Path,
    t: np.ndarray,
    x: np.ndarray,
    u: np.ndarray | None,
    rep: Any,
    plot: Path | None,
    report: Path | None,
) -> None:
    """The figure and HTML report of ``validate`` (measured-state models)."""
    if plot is not None:
        from ._optional import pyplot
        from .files import save_figure
        from .report import validation_figure

        fig = validation_figure(model, t, x, rep.simulation)
        save_figure(fig, plot, inputs=[model_file, data])
        pyplot().close(fig)
    if report is not None:
        from .report import write_report

        write_report(
            report,
            model,
            t,
            x,
            u,
            rep,
            title=f"taylorid: {model_file.name} on {data.name}",
            inputs=[model_file, data],
        )


# --------------------------------------------------------------------- equations
@app.command()
def equations(
    model_file: Annotated[Path, typer.Argument(metavar="MODEL", help="Model file (JSON).")],
    format: Annotated[str, typer.Option("--format", "-f", help="text, latex or python.")] = "text",
    precision: Annotated[int, typer.Option(help="Digits after the decimal point.")] = 4,
    min_contribution: Annotated[
        float, typer.Option(help="Hide terms below this fraction of an equation's RMS.")
    ] = 0.0,
) -> None:
    """Print a model's equations as text, LaTeX, or a Python function.

    Example: taylorid equations model.json --format latex
    """
    from .iomodel import TaylorIOModel
    from .persistence import load_model

    model = load_model(model_file)
    if isinstance(model, TaylorIOModel):
        if format != "text":
            raise DataError("input-output models print as --format text only (for now).")
        _echo(model.equations(precision=precision))
        return
    if format == "text":
        _echo(model.equations(precision=precision, min_contribution=min_contribution))
    elif format in ("latex", "python"):
        from .export import export_equations

        _echo(export_equations(model, format, precision, min_contribution))
    else:
        raise ValueError(f"--format must be text, latex or python; got {format!r}.")


# ----------------------------------------------------------------- paper, demo
@app.command()
def demo(
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Folder for CSV files and the figure.")
    ] = Path("demo-output"),
    no_figure: Annotated[bool, typer.Option("--no-figure", help="Do not draw demo.png.")] = False,
) -> None:
    """Identify the paper's flexible-joint robot from simulated data and validate it.

    Example: taylorid demo --out demo-output
    """
    from .demo import run_demo
    from .files import check_output_dir

    check_output_dir(out)
    run_demo(out, figure=not no_figure, echo=typer.echo)


@app.command()
def reproduce(
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Folder for the table and figures.")
    ] = Path("reproduce-output"),
    n_random: Annotated[
        int, typer.Option(help="Random 62-sample subsets for the rank test.")
    ] = 200,
    duration: Annotated[float, typer.Option(help="Length of each experiment [s].")] = 10.0,
    no_figures: Annotated[bool, typer.Option("--no-figures", help="Skip the figures.")] = False,
) -> None:
    """Reproduce the paper's sample-selection study (Section 4) and test its conclusion.

    Example: taylorid reproduce --out reproduce-output
    """
    from .files import check_output_dir
    from .study import reproduce as run

    check_output_dir(out)
    with _progress_bar("reproducing the paper's study") as bar:
        result = run(
            out, n_random=n_random, duration=duration, figures=not no_figures, progress=bar
        )
    typer.echo(result.markdown())
    typer.echo("")
    typer.echo(result.summary())
    typer.echo(f"\nwrote {len(result.files)} files to {out}")


@app.command("noise-study")
def noise_study_cmd(
    duration: Annotated[float, typer.Option(help="Length of each experiment [s].")] = 10.0,
) -> None:
    """Derivative estimators and the integral form on noisy robot logs (1 % and 5 % noise).

    Example: taylorid noise-study
    """
    from .study import noise_study

    with _progress_bar("noise study") as bar:
        result = noise_study(duration=duration, progress=bar)
    typer.echo(result.markdown())


@app.command()
def benchmark(
    name: Annotated[str, typer.Argument(help="silverbox, emps, daisy_robot_arm or bouc_wen.")],
    data: Annotated[Path, typer.Option("--data", help="Folder holding the benchmark's own files.")],
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Folder for the figure.")] = None,
    peers: Annotated[
        list[str] | None,
        typer.Option(
            "--peers",
            help="Also run peers on the same protocol: sysidentpy, pysindy (taylorid[bench]).",
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Fit a real benchmark by its protocol and print its own metric for every test set.

    Example: taylorid benchmark silverbox --data path/to/silverbox --peers sysidentpy,pysindy
    """
    from .files import check_output_dir
    from .recipes import run_benchmark

    if out is not None:
        check_output_dir(out)
    with _status(f"fitting {name}"):
        res = run_benchmark(name, data, peers=tuple(_split(peers)), out=out)
    diag = res.info["diagnostics"]
    payload = {
        "benchmark": name,
        "metric": res.metric,
        "scores": res.scores,
        "published": res.published,
        "chosen": res.info["chosen"],
        "held_out_mse": res.info["held_out_mse"],
        "settings": res.info["shared"],
        "peers": res.info["peers"],
        "fit": {
            k: {
                "n_states": res.models[k].n_states_,
                "order_selection": d.get("order_selection"),
                "fit_seconds": d.get("fit_seconds"),
                "stages": d.get("stages"),
            }
            for k, d in diag.items()
        },
    }
    text = res.table() + (f"\nwrote {out / ('benchmark_' + name + '.png')}" if out else "")
    _emit(payload, as_json, text)


def _bare(exc: BaseException) -> str:
    """What to say for an error that carries no message (never a bare ``error:``)."""
    if isinstance(exc, MemoryError):
        return "out of memory; use a smaller problem (lower degrees, fewer samples, or --chunk)."
    return f"{type(exc).__name__} without a message (please report this)."


def main() -> None:
    """Entry point: user errors become one line on stderr and exit status 2."""
    try:
        code = app(standalone_mode=False)
        if isinstance(code, int) and code:
            sys.exit(code)  # a command's typer.Exit(code): click returns it in this mode
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        typer.echo("Aborted.", err=True)
        sys.exit(130)
    except USER_ERRORS as exc:
        msg = " ".join(printable(str(exc)).split()) or _bare(exc)
        typer.echo(f"error: {msg}", err=True)
        sys.exit(2)
    except Exception as exc:
        # Usage errors (bad option, missing argument) carry their own message and
        # exit code (2); typer raises click's or its own class depending on version.
        if hasattr(exc, "show") and hasattr(exc, "exit_code"):
            exc.show()
            sys.exit(exc.exit_code)
        raise


if __name__ == "__main__":  # pragma: no cover
    main()
