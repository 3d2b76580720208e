"""``taylorid demo``, ``reproduce``, ``noise-study``, ``benchmark``: built-in studies."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ._app import (
    app,
    emit,
    fit_progress,
    progress_bar,
    split,
)


# ----------------------------------------------------------------- paper, demo
@app.command()
def demo(
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Folder for CSV files and the figure.")
    ] = Path("demo-output"),
    figure: Annotated[
        bool, typer.Option("--figure/--no-figure", help="Draw demo.png (needs matplotlib).")
    ] = True,
) -> None:
    """Identify the paper's flexible-joint robot from simulated data and validate it.

    Examples:

    \b
      taylorid demo --out demo-output
    """
    from ..files._safe import check_output_dir
    from ..studies.demo import run_demo

    check_output_dir(out)
    run_demo(out, figure=figure, echo=typer.echo)


@app.command()
def reproduce(
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Folder for the table and figures.")
    ] = Path("reproduce-output"),
    n_random: Annotated[
        int, typer.Option(help="Random 62-sample subsets for the rank test.")
    ] = 200,
    duration: Annotated[float, typer.Option(help="Length of each experiment [s].")] = 10.0,
    figures: Annotated[
        bool, typer.Option("--figures/--no-figures", help="Draw one figure per configuration.")
    ] = True,
) -> None:
    """Reproduce the paper's sample-selection study (Section 4) and test its conclusion.

    Examples:

    \b
      taylorid reproduce --out reproduce-output
    """
    from ..files._safe import check_output_dir
    from ..studies.paper import reproduce as run

    check_output_dir(out)
    with progress_bar("reproducing the paper's study") as bar:
        result = run(out, n_random=n_random, duration=duration, figures=figures, progress=bar)
    typer.echo(result.markdown())
    typer.echo("")
    typer.echo(result.summary())
    typer.echo(f"\nwrote {len(result.files)} files to {out}")


@app.command("noise-study")
def noise_study_cmd(
    duration: Annotated[float, typer.Option(help="Length of each experiment [s].")] = 10.0,
) -> None:
    """Derivative estimators and the integral form on noisy robot logs (1 % and 5 % noise).

    Examples:

    \b
      taylorid noise-study
    """
    from ..studies.paper import noise_study

    with progress_bar("noise study") as bar:
        result = noise_study(duration=duration, progress=bar)
    typer.echo(result.markdown())


@app.command()
def benchmark(
    name: Annotated[
        str,
        typer.Argument(
            metavar="NAME",
            help="silverbox, emps, daisy_robot_arm, bouc_wen, cascaded_tanks or "
            "wiener_hammerstein_2009.",
        ),
    ],
    data: Annotated[Path, typer.Option("--data", help="Folder holding the benchmark's own files.")],
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            help="Folder for the figure and the chosen model's HTML report on each test set.",
        ),
    ] = None,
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

    Examples:

    \b
      taylorid benchmark silverbox --data path/to/silverbox --peers sysidentpy,pysindy
    """
    from ..files._safe import check_output_dir
    from ..studies.benchmarks import run_benchmark

    if out is not None:
        check_output_dir(out)
    with fit_progress(f"fitting {name}") as progress:
        res = run_benchmark(name, data, peers=tuple(split(peers)), out=out, progress=progress)
    diag = res.info["diagnostics"]
    payload = {
        "benchmark": name,
        "metric": res.metric,
        "scores": res.scores,
        "published": res.published,
        "chosen": res.info["chosen"],
        "held_out_mse": res.info["held_out_mse"],
        "selection": res.info["selection"],
        "fit_seconds": res.info["fit_seconds"],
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
    emit(payload, as_json, text)
