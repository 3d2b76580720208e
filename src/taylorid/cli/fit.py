"""``taylorid fit``: measured-state and input-output models from a data file."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from .._version import __version__
from ..exceptions import DataError
from ._app import (
    app,
    check_outputs,
    echo,
    emit,
    parse_degrees,
    parse_terms,
    split,
    status,
)


# --------------------------------------------------------------------------- fit
@app.command()
def fit(
    data: Annotated[
        Path, typer.Argument(metavar="DATA", help="Data file: .csv .tsv .txt .parquet .mat .npz")
    ],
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
    bias: Annotated[
        bool, typer.Option("--bias/--no-bias", help="Include the constant term.")
    ] = False,
    term: Annotated[
        list[str] | None,
        typer.Option("--term", help="Extra term KIND:VAR[:SCALE], e.g. sign:x2 or tanh:x2:0.01."),
    ] = None,
    differentiation: Annotated[
        str,
        typer.Option(
            "--differentiation",
            "--derivative",
            help="Derivative estimator: auto, fd, savgol, spline, whittaker, kalman "
            "(--derivative is the old name).",
        ),
    ] = "auto",
    integral: Annotated[
        bool,
        typer.Option(
            "--integral/--no-integral", help="The integral (weak) form instead of derivatives."
        ),
    ] = False,
    window: Annotated[int, typer.Option(help="Window of the integral form, in samples.")] = 20,
    discrete: Annotated[
        bool,
        typer.Option(
            "--discrete/--no-discrete", help="A discrete-time model x[k+1] = f(x[k], u[k])."
        ),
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
        bool,
        typer.Option(
            "--continuous/--no-continuous", help="Input-output models: continuous time x' = f."
        ),
    ] = False,
    feedthrough: Annotated[
        bool,
        typer.Option(
            "--feedthrough/--no-feedthrough",
            help="Input-output models: u[k] acts on y[k] directly.",
        ),
    ] = True,
    max_iter: Annotated[
        int, typer.Option(help="Input-output models: optimiser iterations per stage.")
    ] = 100,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Fit a model to a data file, save it, print its equations and diagnostics.

    With --state columns: measured states (the paper's method). Without: an
    input-output model with latent states fitted by simulation error.

    Examples:

    \b
      taylorid fit log.csv --state th1,th1_dot,th2,th2_dot,Ia --input Vm --time t -o m.json
      taylorid fit est.csv --input u --output y --dt 4 --states 2 -o m.json
    """
    from ..model import TaylorModel
    from ..statetasks import fit_state_file, solver_from_options

    check_outputs([out], [data])
    s_cols, i_cols, o_cols = split(state), split(input), split(output)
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
    solv = solver_from_options(
        solver,
        alpha=alpha,
        threshold=threshold,
        select=select,
        start=start,
        spacing=spacing,
        seed=seed,
    )
    model = TaylorModel(
        degrees=parse_degrees(degrees),
        include_bias=bias,
        extra_terms=None,
        solver=solv if solver != "lstsq" else None,
        differentiation=differentiation,
        time="discrete" if discrete else "continuous",
        formulation="integral" if integral else "derivative",
        window=window,
    )
    if term:
        model.set_params(extra_terms=parse_terms(term, s_cols + i_cols))
    with status(f"fitting {data.name}"):
        done = fit_state_file(
            data, model, s_cols, i_cols, o_cols, split(state_dot), time=time, dt=dt
        )
    for w in done.warnings:
        echo(f"warning: {w}", err=True)
    options = {
        "degrees": degrees,
        "bias": bias,
        "term": term,
        "differentiation": differentiation,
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
        "streamed": done.streamed,
    }
    d = model.diagnostics_
    label = f"lstsq ({d['path']}, streamed)" if done.streamed else d["method"]
    save_and_report(model, out, data, done.columns, options, as_json, label)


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
    from ..iotasks import fit_io_file

    if not outputs:
        raise DataError(
            "give --state columns (measured states) or --output columns (input-output)."
        )
    degs = tuple(
        d for d in parse_degrees(degrees or "2,3") if d != 1
    )  # the linear part is always in
    params: dict[str, Any] = {"degrees": degs, "include_bias": bias, "max_iter": max_iter}
    params["feedthrough"] = feedthrough
    params["time"] = "continuous" if continuous else "discrete"
    if lags is not None:
        na_nb = parse_degrees(lags)
        if len(na_nb) != 2:
            raise DataError(f"--lags takes NA,NB (two integers), got {lags!r}.")
        params.update(structure="lagged", lags=na_nb)
    elif states != "auto":
        if not states.isdigit() or int(states) < 1:
            raise DataError(f"--states takes a positive integer or auto, got {states!r}.")
        params["n_states"] = int(states)
    with status(f"fitting {data.name}"):
        model, warned = fit_io_file(data, inputs, outputs, time_column=time, dt=dt, **params)
    for w in warned:
        echo(f"warning: {w}", err=True)
    columns = {"inputs": model.input_names_, "outputs": model.output_names_, "time": time}
    options = {**params, "dt": dt, "degrees": list(degs)}
    model.save(out, provenance=provenance(data, columns, options), inputs=[data])
    d = model.diagnostics_
    form = "lagged" if lags is not None else f"{model.n_states_} latent states"
    text = (
        model.equations(precision=4)
        + f"\n\n{form}, {d['n_parameters']} parameters, held-out MSE (scaled) "
        + f"{d['held_out_mse']:.3g}, {d['fit_seconds']:.1f} s"
        + f"\nwrote {out}"
    )
    payload = {"model": str(out), "equations": model.equations().splitlines(), "diagnostics": d}
    emit(payload, as_json, text)


def provenance(data: Path, columns: dict[str, Any], options: dict[str, Any]) -> dict[str, Any]:
    """What a model file records of where it came from (the data file, columns, options)."""
    from ..files import file_sha256

    return {
        "data_file": data.name,
        "data_sha256": file_sha256(data),
        "columns": columns,
        "options": options,
        "taylorid_version": __version__,
    }


def save_and_report(
    model: Any,
    out: Path,
    data: Path,
    columns: dict[str, Any],
    options: dict[str, Any],
    as_json: bool,
    label: str,
) -> None:
    """Save a fitted model with its provenance; print its equations and diagnostics."""
    model.save(out, provenance=provenance(data, columns, options), inputs=[data])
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
    emit(payload, as_json, text)
