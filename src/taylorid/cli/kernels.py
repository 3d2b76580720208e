"""``taylorid compile``: the compiled kernels, compiled now rather than in the first fit."""

from __future__ import annotations

import os
from typing import Annotated

import typer

from ..exceptions import DataError
from ..utils._kernel_choice import kernel_choice
from ._app import app, emit


@app.command("compile")
def compile_cmd(
    jobs: Annotated[
        int,
        typer.Option(
            "--jobs", "-j", help="Processes that compile at once; 0, the default: a core each."
        ),
    ] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Compile the Numba kernels into Numba's cache, so that the first fit loads them.

    Without Numba (the ``fast`` extra) there is nothing to compile. ``make`` runs this
    after installing.

    Examples:

    \b
      taylorid compile
      taylorid compile --jobs 1
    """
    from ..dynamics._compile import KERNELS, compile_kernels

    if jobs < 0:
        raise DataError(f"--jobs takes a number of processes (0: one a core), got {jobs}.")
    jobs = min(jobs or os.cpu_count() or 1, len(KERNELS))  # one kernel a process at most
    seconds: dict[str, float] = {}

    def report(name: str, sec: float) -> None:
        seconds[name] = sec
        if not as_json:
            typer.echo(f"{name}: ready ({sec:.1f} s)", err=True)

    loaded = compile_kernels(jobs=jobs, progress=report)
    cache = os.environ.get("NUMBA_CACHE_DIR") or "beside the installed package (__pycache__)"
    payload = {"compiled": seconds, "loaded": loaded, "jobs": jobs, "cache": cache}
    if not loaded:
        text = (
            "TAYLORID_KERNEL=numpy: the NumPy path runs, and needs no compiling"
            if kernel_choice() == "numpy"
            else "numba is not installed: the NumPy path needs no compiling "
            "(pip install 'taylorid[fast]' for the compiled kernels)"
        )
    else:
        text = (
            f"{len(loaded)} kernels compiled or loaded, in {jobs} "
            f"process{'es' if jobs > 1 else ''}; Numba's cache: {cache}"
        )
    emit(payload, as_json, text)
