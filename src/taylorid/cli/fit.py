"""``taylorid fit``: measured-state and input-output models from a data file."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

import typer

from .._version import __version__
from ..exceptions import DataError
from ._app import (
    PanelCommand,
    app,
    check_outputs,
    echo,
    emit,
    fit_progress,
    parse_degrees,
    parse_terms,
    split,
    status,
)

# --------------------------------------------------------------------------- fit
#: The headings of ``fit --help``: options for every file, then each kind of model's.
PANEL_DATA = "Data, model file and basis"
PANEL_STATE = "Measured-state models (with --state)"
PANEL_IO = "Input-output models (without --state)"


@app.command(cls=PanelCommand)
def fit(
    data: Annotated[
        Path, typer.Argument(metavar="DATA", help="Data file: .csv .tsv .txt .parquet .mat .npz")
    ],
    out: Annotated[
        Path,
        typer.Option("--out", "-o", help="Model file to write (JSON).", rich_help_panel=PANEL_DATA),
    ],
    state: Annotated[
        list[str] | None,
        typer.Option(
            "--state",
            "-x",
            help="State column (name or 0-based index); repeat or comma-separate. Without it, "
            "--output columns make an input-output model with latent states.",
            rich_help_panel=PANEL_DATA,
        ),
    ] = None,
    input: Annotated[
        list[str] | None,
        typer.Option("--input", "-u", help="Input column(s).", rich_help_panel=PANEL_DATA),
    ] = None,
    time: Annotated[
        str | None, typer.Option("--time", "-t", help="Time column.", rich_help_panel=PANEL_DATA)
    ] = None,
    dt: Annotated[
        float | None,
        typer.Option(
            help="Sampling interval, if there is no time column.", rich_help_panel=PANEL_DATA
        ),
    ] = None,
    output: Annotated[
        list[str] | None,
        typer.Option(
            "--output", "-y", help="Output column(s) for y = g(x, u).", rich_help_panel=PANEL_DATA
        ),
    ] = None,
    state_dot: Annotated[
        list[str] | None,
        typer.Option(
            "--state-dot",
            help="Measured derivative columns (skips estimation).",
            rich_help_panel=PANEL_STATE,
        ),
    ] = None,
    degrees: Annotated[
        str | None,
        typer.Option(
            help="Degrees of the Taylor basis, 1 the linear part (default 1,3 with --state, "
            "else 1,2,3).",
            rich_help_panel=PANEL_DATA,
        ),
    ] = None,
    bias: Annotated[
        bool | None,
        typer.Option(
            "--bias/--no-bias",
            help="Constant terms (default: off with --state, on for input-output models).",
            rich_help_panel=PANEL_DATA,
        ),
    ] = None,
    term: Annotated[
        list[str] | None,
        typer.Option(
            "--term",
            help="Extra term KIND:VAR[:SCALE], e.g. sign:x2 or tanh:x2:0.01.",
            rich_help_panel=PANEL_STATE,
        ),
    ] = None,
    differentiation: Annotated[
        str | None,
        typer.Option(
            "--differentiation",
            "--derivative",
            help="Derivative estimator: auto, fd, savgol, spline, whittaker, kalman "
            "(--derivative is the old name; default auto).",
            rich_help_panel=PANEL_STATE,
        ),
    ] = None,
    integral: Annotated[
        bool | None,
        typer.Option(
            "--integral/--no-integral",
            help="The integral (weak) form instead of derivatives.",
            rich_help_panel=PANEL_STATE,
        ),
    ] = None,
    window: Annotated[
        int | None,
        typer.Option(
            help="Window of the integral form, in samples (default 20).",
            rich_help_panel=PANEL_STATE,
        ),
    ] = None,
    discrete: Annotated[
        bool | None,
        typer.Option(
            "--discrete/--no-discrete",
            help="A discrete-time model x[k+1] = f(x[k], u[k]).",
            rich_help_panel=PANEL_STATE,
        ),
    ] = None,
    solver: Annotated[
        str | None,
        typer.Option(help="lstsq (default), exact, ridge or stlsq.", rich_help_panel=PANEL_STATE),
    ] = None,
    alpha: Annotated[
        float | None,
        typer.Option(help="Ridge / STLSQ regularisation (default 0).", rich_help_panel=PANEL_STATE),
    ] = None,
    threshold: Annotated[
        float | None,
        typer.Option(help="STLSQ relative threshold (default 0.01).", rich_help_panel=PANEL_STATE),
    ] = None,
    select: Annotated[
        str | None,
        typer.Option(
            help="Samples for --solver exact: dopt (default), contiguous, random.",
            rich_help_panel=PANEL_STATE,
        ),
    ] = None,
    start: Annotated[
        int | None,
        typer.Option(
            help="First sample (0-based) for --select contiguous.", rich_help_panel=PANEL_STATE
        ),
    ] = None,
    spacing: Annotated[
        int | None,
        typer.Option(help="Sample spacing for --select contiguous.", rich_help_panel=PANEL_STATE),
    ] = None,
    seed: Annotated[
        int | None, typer.Option(help="Seed for --select random.", rich_help_panel=PANEL_STATE)
    ] = None,
    states: Annotated[
        str | None,
        typer.Option(
            help="Input-output models: state dimension, or auto (default).",
            rich_help_panel=PANEL_IO,
        ),
    ] = None,
    lags: Annotated[
        str | None,
        typer.Option(
            help="Input-output models: lagged form with NA,NB output and input lags.",
            rich_help_panel=PANEL_IO,
        ),
    ] = None,
    form: Annotated[
        str | None,
        typer.Option(
            help="Input-output models: auto (default: the state form, and the lagged form "
            "too where the state form does not beat its ARX), state or lagged.",
            rich_help_panel=PANEL_IO,
        ),
    ] = None,
    continuous: Annotated[
        bool | None,
        typer.Option(
            "--continuous/--no-continuous",
            help="Input-output models: continuous time x' = f.",
            rich_help_panel=PANEL_IO,
        ),
    ] = None,
    feedthrough: Annotated[
        bool | None,
        typer.Option(
            "--feedthrough/--no-feedthrough",
            help="Input-output models: u[k] acts on y[k] directly (default on).",
            rich_help_panel=PANEL_IO,
        ),
    ] = None,
    max_iter: Annotated[
        int | None,
        typer.Option(
            help="Input-output models: optimiser iterations per stage (default 100).",
            rich_help_panel=PANEL_IO,
        ),
    ] = None,
    branches: Annotated[
        str | None,
        typer.Option(
            help="Input-output models: branches on learned directions (friction, saturation; "
            "with --lags, along the output's difference too): auto (default, tanh), none, or "
            "kinds such as tanh,abs.",
            rich_help_panel=PANEL_IO,
        ),
    ] = None,
    hysteresis: Annotated[
        str | None,
        typer.Option(
            help="Input-output models: a candidate with a Bouc-Wen hysteresis state, kept if "
            "it wins on held-out data: auto (default, on in the state form), on or off.",
            rich_help_panel=PANEL_IO,
        ),
    ] = None,
    output_map: Annotated[
        str | None,
        typer.Option(
            help="Input-output models: the output map y = g(x, u): auto (default: Taylor "
            "terms tried where a linear map explains less than half of the output), linear "
            "or taylor.",
            rich_help_panel=PANEL_IO,
        ),
    ] = None,
    prune: Annotated[
        bool | None,
        typer.Option(
            "--prune/--no-prune",
            help="Input-output models: remove the chosen model's negligible terms, kept only "
            "if held-out data agree (default on).",
            rich_help_panel=PANEL_IO,
        ),
    ] = None,
    time_budget: Annotated[
        float | None,
        typer.Option(
            help="Input-output models: seconds the fit may spend on what it can skip (the "
            "later candidates, pruning, the standard errors); it says what it skipped.",
            rich_help_panel=PANEL_IO,
        ),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            help="Input-output models: a Dask scheduler's address (tcp://host:8786) whose "
            "workers simulate the fit's windows (taylorid[dask]).",
            rich_help_panel=PANEL_IO,
        ),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Machine-readable output.", rich_help_panel=PANEL_DATA)
    ] = False,
) -> None:
    """Fit a model to a data file, save it, print its equations and diagnostics.

    With --state columns: measured states (the paper's method). Without: an
    input-output model with latent states fitted by simulation error.

    Examples:

    \b
      taylorid fit log.csv --state th1,th1_dot,th2,th2_dot,Ia --input Vm --time t -o m.json
      taylorid fit est.csv --input u --output y --dt 4 --states 2 -o m.json
    """
    from ..state._model import TaylorModel
    from ._state_jobs import fit_state_file, solver_from_options

    check_outputs([out], [data], (".json",))
    if time is not None and dt is not None:
        raise DataError("give --time or --dt, not both.")
    s_cols, i_cols, o_cols = split(state), split(input), split(output)
    given = {k: v for k, v in locals().items() if k in _STATE_ONLY + _IO_ONLY and v is not None}
    kind, other = ("state", _IO_ONLY) if s_cols else ("io", _STATE_ONLY)
    wrong = [k for k in other if k in given]
    if wrong:
        flags = ", ".join("--" + k.replace("_", "-") for k in wrong)
        raise DataError(
            f"{flags} {'is' if len(wrong) == 1 else 'are'} for "
            + (
                "input-output models (no --state); this fit has --state columns."
                if kind == "state"
                else "measured-state models (--state COL...); this is an input-output fit."
            )
        )
    if not s_cols:
        _fit_io(data, out, i_cols, o_cols, time, dt, degrees, bias, term, given, as_json)
        return
    defaults = TaylorModel().get_params()
    degs = parse_degrees(degrees) if degrees is not None else defaults["degrees"]
    solver = solver or "lstsq"
    solv = solver_from_options(
        solver,
        alpha=0.0 if alpha is None else alpha,
        threshold=0.01 if threshold is None else threshold,
        select=select or "dopt",
        start=start or 0,
        spacing=1 if spacing is None else spacing,
        seed=seed,
    )
    model = TaylorModel(
        degrees=degs,
        include_bias=defaults["include_bias"] if bias is None else bias,
        extra_terms=None,
        solver=solv if solver != "lstsq" else None,
        differentiation=differentiation or "auto",
        time="discrete" if discrete else "continuous",
        formulation="integral" if integral else "derivative",
        window=defaults["window"] if window is None else window,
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
        "degrees": ",".join(str(d) for d in degs),
        "bias": model.include_bias,
        "term": term,
        "differentiation": model.differentiation,
        "integral": bool(integral),
        "window": model.window,
        "discrete": bool(discrete),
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
    save_and_report(model, out, data, done.columns, options, as_json, label, done.sha256)


#: Options of one model kind only: given for the other kind, they are refused by name.
_STATE_ONLY = (
    "state_dot",
    "differentiation",
    "integral",
    "window",
    "discrete",
    "solver",
    "alpha",
    "threshold",
    "select",
    "start",
    "spacing",
    "seed",
)
_IO_ONLY = (
    "states",
    "lags",
    "form",
    "continuous",
    "feedthrough",
    "max_iter",
    "branches",
    "hysteresis",
    "output_map",
    "prune",
    "time_budget",
    "scheduler",
)


def _branches_option(text: str) -> Any:
    """``--branches``: ``auto``, ``none`` or kinds, checked before any file is read."""
    from ..structures import check_branch_kinds

    if text in ("auto", "none"):
        return None if text == "none" else "auto"
    try:
        kinds = check_branch_kinds([k.strip() for k in text.split(",")])
    except ValueError as exc:
        raise DataError(f"--branches: {exc}") from None
    return kinds


def _fit_io(
    data: Path,
    out: Path,
    inputs: list[str],
    outputs: list[str],
    time: str | None,
    dt: float | None,
    degrees: str | None,
    bias: bool | None,
    term: list[str] | None,
    given: dict[str, Any],
    as_json: bool,
) -> None:
    """``taylorid fit`` for input-output records (no --state): a `TaylorIOModel`.

    Every parameter not given on the command line is the estimator's own default.
    """
    from ..latent._model import TaylorIOModel
    from ._io_jobs import connect_scheduler, fit_io_file

    if not outputs:
        raise DataError(
            "give --state columns (measured states) or --output columns (input-output)."
        )
    if term:
        raise DataError(
            "--term names columns of measured states; an input-output model's extra terms "
            "act on latent states: give them in Python (TaylorIOModel(extra_terms=...))."
        )
    params: dict[str, Any] = {}
    if degrees is not None:
        params["degrees"] = parse_degrees(degrees)
    if bias is not None:
        params["include_bias"] = bias
    for key in ("feedthrough", "max_iter", "prune"):
        if key in given:
            params[key] = given[key]
    if "time_budget" in given:
        budget = given["time_budget"]
        if not (math.isfinite(budget) and budget > 0):
            raise DataError(f"--time-budget takes a positive number of seconds, got {budget!r}.")
        params["time_budget"] = budget
    if given.get("continuous"):
        params["time"] = "continuous"
    lags, states = given.get("lags"), given.get("states")
    if "branches" in given:
        params["branches"] = _branches_option(given["branches"])
    if "hysteresis" in given:
        choice = {"auto": "auto", "on": True, "off": False}.get(given["hysteresis"])
        if choice is None:
            raise DataError(f"--hysteresis takes auto, on or off, got {given['hysteresis']!r}.")
        if choice is True and lags is not None:
            raise DataError("--hysteresis applies to the state form; leave it out with --lags.")
        params["hysteresis"] = choice
    if "output_map" in given:
        choice = {"auto": "auto", "linear": False, "taylor": True}.get(given["output_map"])
        if choice is None:
            raise DataError(
                f"--output-map takes auto, linear or taylor, got {given['output_map']!r}."
            )
        if choice is True and lags is not None:
            raise DataError("--output-map applies to the state form; leave it out with --lags.")
        params["nonlinear_output"] = choice
    structure = given.get("form")
    if structure is not None:
        if structure not in ("auto", "state", "lagged"):
            raise DataError(f"--form takes auto, state or lagged, got {structure!r}.")
        if lags is not None and structure != "lagged":
            raise DataError(f"--lags is the lagged form; leave it out with --form {structure}.")
        params["structure"] = structure
    if lags is not None or structure == "lagged":
        if states is not None:
            raise DataError("give --lags (the lagged form) or --states, not both.")
    if lags is not None:
        na_nb = parse_degrees(lags, "--lags", "4,4")
        if len(na_nb) != 2:
            raise DataError(f"--lags takes NA,NB (two integers), got {lags!r}.")
        params.update(structure="lagged", lags=na_nb)
    elif states is not None and states != "auto":
        if not states.isdigit() or int(states) < 1:
            raise DataError(f"--states takes a positive integer or auto, got {states!r}.")
        params["n_states"] = int(states)
    client = connect_scheduler(given["scheduler"]) if "scheduler" in given else None
    try:
        with fit_progress(f"fitting {data.name}") as progress:
            model, warned, sha256 = fit_io_file(
                data,
                inputs,
                outputs,
                time_column=time,
                dt=dt,
                client=client,
                progress=progress,
                **params,
            )
    finally:
        if client is not None:
            client.close()
    for w in warned:
        echo(f"warning: {w}", err=True)
    columns = {"inputs": model.input_names_, "outputs": model.output_names_, "time": time}
    chosen = TaylorIOModel().get_params() | params
    options = {**chosen, "dt": model.dt_, "degrees": list(model.degrees_)}
    model.save(out, provenance=provenance(data, columns, options, sha256), inputs=[data])
    d = model.diagnostics_
    chosen_form = d["selection"].get("form", "lagged" if model.structure == "lagged" else "state")
    form = f"{model.n_states_} latent states" if chosen_form == "state" else f"{chosen_form} form"
    output_map = d.get("output_map", {}).get("chosen", "linear")
    if output_map != "linear":
        form += ", a polynomial output map" + (
            " (its linear part from the output's internal signal)"
            if output_map == "internal signal"
            else ""
        )
    text = (
        model.equations(precision=4)
        + f"\n\n{form}, {d['n_parameters']} parameters, held-out MSE (scaled) "
        + f"{d['held_out_mse']:.3g}, {d['fit_seconds']:.1f} s"
        + f"\nchosen: {d['selection']['chosen']} ({d['selection']['reason']})"
        + f"\nwrote {out}"
    )
    payload = {"model": str(out), "equations": model.equations().splitlines(), "diagnostics": d}
    emit(payload, as_json, text)


def provenance(
    data: Path, columns: dict[str, Any], options: dict[str, Any], sha256: str | None = None
) -> dict[str, Any]:
    """What a model file records of where it came from (the data file, columns, options).

    ``sha256`` is the file's digest where the fit took it on the bytes it read; else (a
    streamed fit, which re-reads the file per pass anyway) it is read once more for it.
    """
    from ..files._safe import file_sha256

    return {
        "data_file": data.name,
        "data_sha256": sha256 or file_sha256(data),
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
    sha256: str | None = None,
) -> None:
    """Save a fitted model with its provenance; print its equations and diagnostics."""
    model.save(out, provenance=provenance(data, columns, options, sha256), inputs=[data])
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
