"""``taylorid predict``, ``simulate``, ``validate``, ``equations``: a model file on data."""

from __future__ import annotations

import csv
import io
import warnings
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from ..exceptions import DataError
from ._app import (
    InitWindow,
    MeasuredOutputs,
    app,
    check_outputs,
    echo,
    emit,
    load_columns,
    printable,
    say,
    split,
    status,
)


# ----------------------------------------------------------------------- predict
@app.command()
def predict(
    model_file: Annotated[Path, typer.Argument(metavar="MODEL", help="Model file (JSON).")],
    data: Annotated[
        Path, typer.Argument(metavar="DATA", help="Data file with the state and input columns.")
    ],
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="CSV to write (default: standard output).")
    ] = None,
    state: Annotated[
        list[str] | None,
        typer.Option("--state", "-x", help="State columns, if not named as in the model."),
    ] = None,
    input: Annotated[list[str] | None, typer.Option("--input", "-u", help="Input columns.")] = None,
    init_window: InitWindow = None,
    output: MeasuredOutputs = None,
    horizon: Annotated[
        int | None,
        typer.Option(
            help="Input-output models: predict K samples ahead from the measured past "
            "(1: one step; default: the free run)."
        ),
    ] = None,
) -> None:
    """Evaluate f(x, u) (and g(x, u)) at every sample of a data file.

    Input-output models predict their outputs, one column each: the free run
    from the file's inputs after the init window, or with --horizon K the outputs
    predicted K samples ahead from the measured outputs up to K samples before
    (the model's extended Kalman filter), as `TaylorIOModel.predict`.

    Examples:

    \b
      taylorid predict model.json robot.csv -o derivatives.csv
      taylorid predict io.json val.csv --init-window 10 -o y_pred.csv
      taylorid predict io.json val.csv --horizon 5 -o y_5step.csv
    """
    from ..files._persistence import load_model
    from ..latent._model import TaylorIOModel

    check_outputs([out], [model_file, data], (".csv",))
    model = load_model(model_file)
    if isinstance(model, TaylorIOModel):
        if state:
            raise DataError("--state is for measured-state models; this is an input-output model.")
        if horizon is None:
            _simulate_io(model, model_file, data, out, input, output, init_window)
            return
        from ._io_jobs import predict_io_file

        with status("predicting"):
            names, yhat = predict_io_file(
                model, data, horizon, inputs=split(input), outputs=split(output),
                init_window=init_window,
            )  # fmt: skip
        write_csv(out, names, yhat, [model_file, data])
        return
    if horizon is not None:
        raise DataError("--horizon is for input-output models; this model has measured states.")
    refuse_io_options(init_window, output)
    _, x, u, _ = load_columns(data, model, split(state), split(input), None)
    pred = model.predict(x, u)
    suffix = "[k+1]" if model.time == "discrete" else "_dot"
    cols = [pred]
    names = [f"{s}{suffix}" for s in model.state_names_]
    if model.coef_output_ is not None:
        cols.append(model.predict_output(x, u))
        names += [f"{s}_pred" for s in model.output_names_]
    write_csv(out, names, np.hstack(cols), [model_file, data])


def _simulate_io(
    model: Any,
    model_file: Path,
    data: Path,
    out: Path | None,
    input: list[str] | None,
    output: list[str] | None,
    init_window: int | None,
) -> None:
    """Simulated outputs of an input-output model on a data file, written as CSV."""
    from ._io_jobs import simulate_io_file

    with warnings.catch_warnings(record=True) as caught, status("simulating"):
        warnings.simplefilter("always")
        names, ysim, ok, msg = simulate_io_file(
            model, data, inputs=split(input), outputs=split(output), init_window=init_window
        )
    say_warnings(caught)
    write_csv(out, names, ysim, [model_file, data])
    if not ok:
        typer.echo(f"error: simulation diverged: {msg}", err=True)
        raise typer.Exit(1)


def refuse_io_options(init_window: int | None, output: Any, hint: str = "") -> None:
    """Refuse, by name, the input-output options given for a measured-state model."""
    if init_window is not None or output:
        raise DataError(
            "--init-window and --output are for input-output models; this model has measured "
            f"states{hint}."
        )


def say_warnings(caught: list[Any]) -> None:
    """Each warning caught during a command, once, on standard error."""
    for message in dict.fromkeys(str(w.message) for w in caught):
        echo(f"warning: {message}", err=True)


def write_csv(out: Path | None, names: list[str], data: np.ndarray, inputs: list[Path]) -> None:
    from ..files._safe import atomic_write_text

    head = io.StringIO()
    csv.writer(head, lineterminator="\n").writerow(names)  # quoted: a name may hold a comma
    lines = [head.getvalue().rstrip("\n")]
    lines += [",".join(repr(float(v)) for v in row) for row in data]
    text = "\n".join(lines) + "\n"
    if out is None:
        typer.echo(printable(text), nl=False)
    else:
        atomic_write_text(out, text, inputs=inputs)
        say(f"wrote {out} ({data.shape[0]} rows)")


# ---------------------------------------------------------------------- simulate
@app.command()
def simulate(
    model_file: Annotated[Path, typer.Argument(metavar="MODEL", help="Model file (JSON).")],
    data: Annotated[
        Path, typer.Argument(metavar="DATA", help="Data file with the time and input columns.")
    ],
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

    Examples:

    \b
      taylorid simulate model.json robot_test2.csv -o sim.csv
      taylorid simulate m.json val.csv --init-window 4 -o sim.csv
    """
    from ..files._persistence import load_model
    from ..files._readers import read_table
    from ..latent._model import TaylorIOModel

    check_outputs([out], [model_file, data], (".csv",))
    model = load_model(model_file)
    if isinstance(model, TaylorIOModel):
        if x0 is not None or time is not None or hold != "cubic":
            raise DataError(
                "--x0, --time and --hold are for measured-state models; an input-output model "
                "starts from its init window (--init-window) on the sample grid."
            )
        _simulate_io(model, model_file, data, out, input, output, init_window)
        return
    refuse_io_options(init_window, output, " (give --x0 for the initial state)")
    tab = read_table(data)
    prov = getattr(model, "provenance_", {}).get("columns", {})
    time = time if time is not None else prov.get("time")
    if time is None:
        raise DataError("give --time COL: the time column of the data.")
    t = tab.columns([time])[0][:, 0]
    u = None
    if model.n_inputs_:
        cols = split(input) or prov.get("inputs") or model.input_names_
        u = tab.columns(cols)[0]
    if x0 is not None:
        try:
            x_init = np.array([float(v) for v in x0.split(",")])
        except ValueError:
            raise ValueError(f"--x0 takes numbers separated by commas; got {x0!r}.") from None
    else:
        cols = prov.get("states") or model.state_names_
        x_init = tab.columns(cols)[0][0]
    with warnings.catch_warnings(record=True) as caught, status("simulating"):
        warnings.simplefilter("always")
        res = model.simulate(u, t=t, x0=x_init, hold=hold)
    say_warnings(caught)
    names = [time, *model.state_names_] + [f"{s}_sim" for s in model.output_names_]
    cols = [res.t[:, None], res.x] + ([res.y] if res.y is not None else [])
    write_csv(out, names, np.hstack(cols), [model_file, data])
    if not res.success:
        typer.echo(
            f"error: simulation stopped early: {res.message} "
            f"({len(res.t)} of {len(t)} samples written)",
            err=True,
        )
        raise typer.Exit(1)


# ---------------------------------------------------------------------- validate
@app.command()
def validate(
    files: Annotated[
        list[Path],
        typer.Argument(
            metavar="MODEL... DATA",
            help="Model files (JSON), then the validation data file; several input-output "
            "models are compared on it.",
        ),
    ],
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

    Several input-output models: one table (and with --plot or --report, one
    figure) of their free runs on the data, as MATLAB's compare(data, m1, m2).

    Examples:

    \b
      taylorid validate model.json robot_test2.csv --report report.html
      taylorid validate auto.json linear.json val.csv --report compare.html
    """
    from ..files._persistence import load_model
    from ..files._safe import figure_format
    from ..latent._model import TaylorIOModel

    if len(files) < 2:
        raise DataError("give a model file and a data file: taylorid validate MODEL... DATA")
    *model_files, data = files
    model_file = model_files[0]
    check_outputs([plot, report], files)
    if plot is not None:
        figure_format(plot)  # .png, .pdf or .svg, refused now if none
    if report is not None and report.suffix.lower() not in (".html", ".htm"):
        raise DataError(f"{report.name}: the report is HTML; give a path ending in .html.")
    model = load_model(model_file)
    if len(model_files) > 1:
        from ._io_jobs import compare_io_files

        others = [load_model(f) for f in model_files[1:]]
        for f, m in zip(model_files, [model, *others], strict=True):
            if not isinstance(m, TaylorIOModel):
                raise DataError(f"{f.name}: only input-output models are compared; this one "
                                "has measured states.")  # fmt: skip
        cmp = compare_io_files(
            [model, *others], [f.name for f in model_files], data, inputs=split(input),
            outputs=split(output), init_window=init_window, plot=plot, report=report,
            title=f"taylorid: {len(model_files)} models on {data.name}", protect=files,
        )  # fmt: skip
        emit({"rows": cmp.rows, "best": cmp.best()}, as_json, f"{cmp}\nbest: {cmp.best()}")
        return
    if isinstance(model, TaylorIOModel):
        from ._io_jobs import validate_io_file

        if state:
            raise DataError("--state is for measured-state models; this is an input-output model.")
        with warnings.catch_warnings(record=True) as caught, status("validating"):
            warnings.simplefilter("always")
            rep = validate_io_file(
                model, data, inputs=split(input), outputs=split(output), init_window=init_window,
                plot=plot, report=report, title=f"taylorid: {model_file.name} on {data.name}",
                protect=[model_file, data],
            )  # fmt: skip
        say_warnings(caught)
        payload = {"rows": rep.rows, "success": rep.simulation.success}
        emit(payload, as_json, str(rep))
        if not rep.simulation.success:
            raise typer.Exit(1)
        return
    _, x, u, t = load_columns(data, model, split(state), split(input), time)
    if t is None:
        raise DataError("give --time COL: the time column of the data.")
    refuse_io_options(init_window, output)
    with warnings.catch_warnings(record=True) as caught, status("validating"):
        warnings.simplefilter("always")
        rep = model.validate(x, u, t)
    say_warnings(caught)
    with warnings.catch_warnings(record=True):  # overflow of a diverged model: said in the report
        warnings.simplefilter("always")
        _validation_files(model, model_file, data, t, x, u, rep, plot, report)
    payload = {
        "rows": rep.rows,
        "success": rep.simulation.success,
        "message": rep.simulation.message,
    }
    emit(payload, as_json, str(rep))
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
        from ..files._safe import save_figure
        from ..reporting._html import validation_figure
        from ..utils._optional import pyplot

        fig = validation_figure(model, t, x, rep.simulation)
        save_figure(fig, plot, inputs=[model_file, data])
        pyplot().close(fig)
    if report is not None:
        from ..reporting._html import write_report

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
    format: Annotated[
        str, typer.Option("--format", "-f", help="text, latex, python or c (a C99 header).")
    ] = "text",
    precision: Annotated[int, typer.Option(help="Digits after the decimal point.")] = 4,
    min_contribution: Annotated[
        float, typer.Option(help="Hide terms below this fraction of an equation's RMS.")
    ] = 0.0,
) -> None:
    """Print a model's equations as text, LaTeX, a Python module or a C99 header with f and g.

    Input-output models print in their scaled coordinates, with the scaling; their
    Python module takes and gives the user's units.

    Examples:

    \b
      taylorid equations model.json --format latex
      taylorid equations io.json --format python > model_io.py
      taylorid equations io.json --format c > taylorid_model.h
    """
    from ..files._persistence import load_model
    from ..latent._model import TaylorIOModel

    if not 0 <= precision <= 17:
        raise DataError(f"--precision takes 0 to 17 digits, got {precision}.")
    model = load_model(model_file)
    if isinstance(model, TaylorIOModel):
        if min_contribution:
            raise DataError(
                "--min-contribution is for measured-state models (it weighs each term by its "
                "RMS over the fitted data, which an input-output model file does not keep)."
            )
        if format == "c" and not model.system_.is_lagged:
            echo(model.to_c())  # f, g and the observer that starts it from measurements
        else:
            echo(model.system_.equations(format, precision))
        return
    if format == "text":
        echo(model.equations(precision=precision, min_contribution=min_contribution))
    elif format in ("latex", "python", "c"):
        from ..reporting._printing import export_equations

        echo(export_equations(model, format, precision, min_contribution))
    else:
        raise ValueError(f"--format must be text, latex, python or c; got {format!r}.")
