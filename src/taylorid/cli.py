"""The ``taylorid`` command line."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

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

#: Errors that are the user's to fix: one line on stderr, exit status 2.
USER_ERRORS = (DataError, ModelFileError, ValueError, FileNotFoundError, ImportError, MemoryError)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"taylorid {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show the version.")
    ] = False,
) -> None:
    """taylorid: multivariable Taylor-series identification with D-optimal samples."""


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
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress messages.")] = False,
) -> None:
    """Reproduce the paper's sample-selection study (Section 4) and test its conclusion.

    Example: taylorid reproduce --out reproduce-output
    """
    from .study import reproduce as run

    def progress(msg: str) -> None:
        if not quiet and sys.stderr.isatty():
            typer.echo(f"  {msg}", err=True)

    result = run(
        out, n_random=n_random, duration=duration, figures=not no_figures, progress=progress
    )
    typer.echo(result.markdown())
    typer.echo("")
    typer.echo(result.summary())
    typer.echo(f"\nwrote {len(result.files)} files to {out}")


@app.command("noise-study")
def noise_study_cmd(
    duration: Annotated[float, typer.Option(help="Length of each experiment [s].")] = 10.0,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress messages.")] = False,
) -> None:
    """Derivative estimators and the integral form on noisy robot logs (1 % and 5 % noise).

    Example: taylorid noise-study
    """
    from .study import noise_study

    def progress(msg: str) -> None:
        if not quiet and sys.stderr.isatty():
            typer.echo(f"  {msg}", err=True)

    typer.echo(noise_study(duration=duration, progress=progress).markdown())


def main() -> None:
    """Entry point: user errors become one line on stderr and exit status 2."""
    try:
        app(standalone_mode=False)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        typer.echo("Aborted.", err=True)
        sys.exit(130)
    except USER_ERRORS as exc:
        typer.echo(f"error: {exc}", err=True)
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
