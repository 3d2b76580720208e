"""The ``taylorid`` application, its shared options and helpers, and the entry point.

The commands live beside this module (`taylorid.cli.fit`, `taylorid.cli.run`,
`taylorid.cli.studies`) and register themselves on `app`.
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from typer.core import TyperCommand

from .._version import __version__
from ..exceptions import DataError, ModelFileError

app = typer.Typer(
    name="taylorid",
    help="Identify nonlinear state-space models x' = f(x, u), y = g(x, u) as Taylor polynomials.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # Click's plain help: flag pairs shown, no "<bool>" after each flag
)


class PanelCommand(TyperCommand):
    """Click's plain help with the options under their ``rich_help_panel`` headings.

    Typer groups options by panel only in its Rich help, which this CLI does not use
    (``rich_markup_mode=None``); this keeps the plain help and its grouping.
    """

    def format_options(self, ctx: Any, formatter: Any) -> None:
        args, panels = [], {}
        for param in self.get_params(ctx):
            record = param.get_help_record(ctx)
            if record is None:
                continue
            if param.param_type_name == "argument":
                args.append(record)
            else:
                panel = getattr(param, "rich_help_panel", None) or "Other options"
                panels.setdefault(panel, []).append(record)
        if args:
            with formatter.section("Arguments"):
                formatter.write_dl(args)
        for panel, records in panels.items():
            with formatter.section(panel):
                formatter.write_dl(records)


#: Options shared by the commands that run input-output models on data files.
InitWindow = Annotated[
    int | None,
    typer.Option(help="Input-output models: samples of measured output to start from."),
]
MeasuredOutputs = Annotated[
    list[str] | None, typer.Option("--output", "-y", help="Measured output columns.")
]

#: Errors that are the user's to fix: one line on stderr, exit status 2.
USER_ERRORS = (
    DataError,
    ModelFileError,
    ValueError,
    FileNotFoundError,
    ImportError,
    MemoryError,
    OverflowError,
    FloatingPointError,
    ZeroDivisionError,
)

#: What each command was doing when a computation failed, and what the user can change:
#: a library's own text (NumPy's, SciPy's, Python's) is said after it, never alone.
FAILED = {
    "fit": (
        "the fit's computation failed",
        "the data are probably ill-conditioned (constant, duplicated or huge columns) or the "
        "model is too large for them; check the columns, or use fewer states or lower degrees",
    ),
    "linearize": (
        "the linearisation at the operating point failed",
        "the operating point (--at, --u0) is probably far outside the model's range; try one "
        "nearer the estimation data",
    ),
    "simulate": (
        "the simulation failed",
        "the input probably leaves the range of the estimation data; check its columns and "
        "units, or simulate a shorter span",
    ),
    "predict": (
        "the prediction failed",
        "the data probably leave the range of the estimation data; check the columns and units",
    ),
    "validate": (
        "the validation failed",
        "the data probably leave the range of the estimation data; check the columns and units",
    ),
}
_ANY = ("the command's computation failed", "check the data and options")


class State:
    quiet = False


def printable(text: str) -> str:
    """``text`` without control characters (terminal escapes, bidi overrides), keeping lines.

    Names come from data and model files; printed raw, ``\x1b[...`` would drive the
    user's terminal.
    """
    return "".join(c if c.isprintable() or c in "\n\t" else "?" for c in text)


def echo(text: str, err: bool = False) -> None:
    typer.echo(printable(text), err=err)


def say(msg: str) -> None:
    if not State.quiet and sys.stderr.isatty():
        echo(msg, err=True)


@contextlib.contextmanager
def status(msg: str) -> Iterator[None]:
    """A rich spinner on a terminal's standard error; silent otherwise or with --quiet."""
    if State.quiet or not sys.stderr.isatty():
        yield
        return
    from rich.console import Console

    with Console(stderr=True).status(msg):
        yield


@contextlib.contextmanager
def fit_progress(msg: str) -> Iterator[Any]:
    """Where a long fit's events go (`taylorid.utils._progress`): a terminal's spinner shows
    the latest, any other standard error gets one line an event; nothing with --quiet."""
    from ..utils._progress import describe, printer

    if State.quiet:
        yield None
        return
    if not sys.stderr.isatty():
        yield printer(sys.stderr)
        return
    from rich.console import Console

    with Console(stderr=True).status(msg) as shown:
        yield lambda event: shown.update(f"{msg}: {describe(event)}")


@contextlib.contextmanager
def progress_bar(title: str) -> Iterator[Any]:
    """A rich progress bar on a terminal's standard error: ``cb(message, done, total)``.

    Yields None (no output at all) with --quiet or when standard error is not a terminal.
    """
    if State.quiet or not sys.stderr.isatty():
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
    State.quiet = quiet


def check_outputs(
    outputs: list[Path | None], inputs: list[Path], suffixes: tuple[str, ...] = ()
) -> None:
    """Refuse bad output paths before any work: same file as an input, not a regular file...

    With ``suffixes``, each output must end in one of them: what is written is
    named by its suffix (a model file is ``.json``, a table ``.csv``), and a path
    without one (``-o newdir/``, read as ``newdir``) is not silently made a file.
    """
    from ..files._safe import check_output_file

    for out in outputs:
        if out is None:
            continue
        check_output_file(out, inputs)
        if suffixes and out.suffix.lower() not in suffixes:
            raise DataError(
                f"{out.name}: this command writes {' or '.join(suffixes)} files; give a path "
                f"ending in {suffixes[0]} ({'no suffix' if not out.suffix else out.suffix!r} "
                f"names none of them{'; is it a folder?' if not out.suffix else ''})."
            )


def split(values: list[str] | None) -> list[str]:
    out: list[str] = []
    for v in values or []:
        out += [p.strip() for p in v.split(",") if p.strip()]
    return out


def parse_degrees(text: str, flag: str = "--degrees", example: str = "1,3") -> tuple[int, ...]:
    """Integers separated by commas, for ``flag`` (named in the refusal, with an example)."""
    try:
        degs = tuple(int(p) for p in text.split(",") if p.strip())
    except ValueError:
        raise ValueError(
            f"{flag} takes integers separated by commas, e.g. {example}; got {text!r}."
        ) from None
    if not degs:
        raise ValueError(f"{flag} needs at least one integer, e.g. {example}.")
    return degs


def parse_terms(specs: list[str], names: list[str]) -> list[Any]:
    from ..basis._library import Term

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


def emit(payload: dict[str, Any], as_json: bool, text: str) -> None:
    if as_json:
        from ..files._modelfile import jsonable

        typer.echo(json.dumps(jsonable(payload), indent=1))  # ASCII: control characters escaped
    else:
        echo(text)


def load_columns(
    data: Path, model: Any, states: list[str], inputs: list[str], time: str | None
) -> tuple[Any, np.ndarray, np.ndarray | None, np.ndarray | None]:
    from ..files._readers import read_table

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


def _bare(exc: BaseException) -> str:
    """What to say for an error that carries no message (never a bare ``error:``)."""
    if isinstance(exc, MemoryError):
        return "out of memory; use a smaller problem (lower degrees, fewer samples, or --chunk)."
    return f"{type(exc).__name__} without a message (please report this)."


def _command(argv: list[str]) -> str | None:
    """The subcommand named on the command line (the first word that is one)."""
    names = {c.name or c.callback.__name__ for c in app.registered_commands if c.callback}
    return next((a for a in argv if a in names), None)


def _ours(exc: BaseException) -> bool:
    """Whether ``exc`` was raised by taylorid's own code (its text is written for users)."""
    if isinstance(exc, DataError | ModelFileError):
        return True
    tb, last = exc.__traceback__, None
    while tb is not None:
        last, tb = tb, tb.tb_next
    if last is None:
        return False
    here = Path(__file__).resolve().parents[1]
    return Path(last.tb_frame.f_code.co_filename).resolve().is_relative_to(here)


def user_message(exc: BaseException, command: str | None) -> str:
    """The one line a user reads for ``exc`` raised while ``command`` ran.

    taylorid's own errors say what is wrong and where; a library's (NumPy's
    ``LinAlgError``, Python's "math domain error", an overflow) is said in the
    command's words, what it was doing and what to change, with the library's text
    after it.
    """
    msg = " ".join(printable(str(exc)).split()) or _bare(exc)
    library = isinstance(exc, np.linalg.LinAlgError | ArithmeticError) or not _ours(exc)
    if not library or isinstance(exc, FileNotFoundError | ImportError | MemoryError):
        return msg
    what, advice = FAILED.get(command or "", _ANY)
    return f"{what} ({type(exc).__name__}: {msg[:160]}): {advice}."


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
        typer.echo(f"error: {user_message(exc, _command(sys.argv[1:]))}", err=True)
        sys.exit(2)
    except Exception as exc:
        # Usage errors (bad option, missing argument) carry their own message and
        # exit code (2); typer raises click's or its own class depending on version.
        if hasattr(exc, "show") and hasattr(exc, "exit_code"):
            exc.show()
            sys.exit(exc.exit_code)
        raise
