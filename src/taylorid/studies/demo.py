"""The embedded default job: identify the paper's flexible-joint robot and validate it."""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..files._safe import atomic_write_text, check_output_dir, save_figure
from ..state._model import TaylorModel
from .systems import FlexibleJointRobot, paper_test

__all__ = ["run_demo"]


def run_demo(
    out: str | Path | None = "demo-output",
    *,
    duration: float = 10.0,
    figure: bool = True,
    echo: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Simulate the robot, fit it by least squares on Test 3, validate on Test 2.

    Prints the identified equations next to the true Taylor coefficients and
    the validation figures; writes ``robot_test3.csv``, ``robot_test2.csv``
    and ``demo.png`` into ``out``. Returns the figures as a dict.
    """
    t0 = time.perf_counter()
    robot = FlexibleJointRobot()
    names = list(robot.state_names)
    fit_exp, val_exp = paper_test(3, duration=duration), paper_test(2, duration=duration)
    fit = robot.simulate(fit_exp.t, fit_exp.u)
    val = robot.simulate(val_exp.t, val_exp.u)
    echo(
        f"Flexible-joint robot (Quanser SRV02 + flexible joint defaults): 5 states, input Vm.\n"
        f"Fit on {fit_exp.name} ({len(fit.t)} samples, {duration:g} s at 1 kHz), "
        f"validate on {val_exp.name}. Basis: degrees (1, 3), L = 62 terms per equation."
    )
    model = TaylorModel(degrees=(1, 3)).fit(
        fit.x, fit.u, x_dot=fit.x_dot, state_names=names, input_names=["Vm"]
    )
    d = model.diagnostics_
    echo(
        f"least squares: rank {d['rank']}/{d['n_features']}, cond {d['cond']:.3g} "
        f"(column-scaled), {d['n_samples']} samples"
    )
    truth = robot.taylor_coefficients((1, 3))
    echo("\nIdentified equations (terms contributing at least 1 % of each equation's RMS):")
    for line in model.equations(precision=4, min_contribution=1e-2).splitlines():
        echo(f"  {line}")
    echo("\nNonzero true Taylor coefficients against the identified ones:")
    echo(f"  {'equation':<10} {'term':<10} {'true':>14} {'identified':>14} {'rel. error':>11}")
    worst = 0.0
    for i, j in zip(*np.nonzero(truth), strict=True):
        rel = abs(model.coef_[i, j] - truth[i, j]) / abs(truth[i, j])
        worst = max(worst, rel)
        echo(
            f"  {names[i] + chr(39):<10} {model.feature_names_[j]:<10} {truth[i, j]:>14.6g} "
            f"{model.coef_[i, j]:>14.6g} {rel:>11.2e}"
        )
    report = model.validate(val.x, val.u, val.t, x_dot=val.x_dot)
    echo(f"\nValidation on {val_exp.name} (NRMSE = RMSE / std of the measured signal):")
    echo(str(report))
    files = []
    if out is not None:
        out = check_output_dir(out)
        for data, exp in ((fit, fit_exp), (val, val_exp)):
            path = out / f"robot_{exp.name.split('-')[0]}.csv"
            buf = io.StringIO()
            w = csv.writer(buf, lineterminator="\n")
            w.writerow(["t", *names, "Vm", *[f"d_{n}" for n in names]])
            for k in range(len(data.t)):
                row = [*data.x[k], data.u[k, 0], *data.x_dot[k]]
                w.writerow([f"{data.t[k]:.6g}", *(repr(float(v)) for v in row)])
            atomic_write_text(path, buf.getvalue())
            files.append(path)
        if figure:
            try:
                from ..utils._optional import pyplot

                plt = pyplot()
            except ImportError as exc:
                echo(f"(no figure: {exc})")
            else:
                sim = report.simulation
                fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
                for ax, i, label in zip(
                    axes, (0, 2), ("link angle th1 [rad]", "motor angle th2 [rad]"), strict=True
                ):
                    ax.plot(val.t, val.x[:, i], "k", lw=1.2, label="true")
                    ax.plot(sim.t, sim.x[:, i], "r--", lw=1.0, label="identified model, free run")
                    ax.set_ylabel(label)
                    ax.legend(loc="upper right", fontsize=8)
                axes[-1].set_xlabel("t [s]")
                fig.suptitle(
                    f"Flexible-joint robot: fitted on {fit_exp.name}, validated on {val_exp.name}"
                )
                fig.tight_layout()
                save_figure(fig, out / "demo.png")
                plt.close(fig)
                files.append(out / "demo.png")
        echo("\nwrote " + ", ".join(str(f) for f in files))
    elapsed = time.perf_counter() - t0
    echo(f"done in {elapsed:.1f} s")
    return {
        "max_rel_error_true_terms": worst,
        "validation": report.rows,
        "files": [str(f) for f in files],
        "seconds": elapsed,
    }
