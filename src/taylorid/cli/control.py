"""``taylorid linearize``: a model's linearisation at an operating point, for control design."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from ..utils._validation import parse_numbers
from ._app import app, emit


def _numbers(text: str | None, what: str, count: int) -> np.ndarray | None:
    """The numbers of ``--at`` or ``--u0``, by the data readers' number rule."""
    return None if text is None else parse_numbers(text, what, count)


def _units(system: Any) -> str:
    """What the matrices' rows and columns are in: the states are the model's own coordinates."""
    if system.kind == "latent":
        return (
            "units: x is the model's scaled latent state; B and D are per unit of "
            f"{', '.join(system.input_names)} and C, D in units of "
            f"{', '.join(system.output_names)} (the user's units)"
        )
    return "units: the data's own units for x, u and y"


def _matrix(name: str, a: np.ndarray) -> str:
    rows = [" ".join(f"{v: .6g}" for v in row) for row in np.atleast_2d(a)]
    return f"{name} =\n" + "\n".join("  " + r for r in rows) if a.size else f"{name} = (empty)"


def continuous_poles(poles: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The continuous poles ``log(z) / dt`` of discrete poles, their natural frequency and damping.

    A pole on the negative real axis (or at zero) has no continuous equivalent: NaN.
    """
    z = np.asarray(poles, dtype=complex)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where((np.abs(z) > 0) & ~((z.imag == 0) & (z.real < 0)), np.log(z) / dt, np.nan)
        wn = np.abs(s)
        zeta = np.where(wn > 0, -s.real / wn, np.nan)
    return s, wn, zeta


def _continuous_line(z: complex, s: complex, wn: float, zeta: float) -> str:
    """One pole's continuous equivalent, or why it has none (at 0, or on the negative axis)."""
    if abs(z) == 0:
        return "  pole at z = 0 (a pure delay): no continuous equivalent"
    if z.imag == 0 and z.real < 0:
        return f"  pole at z = {z.real:.6g} on the negative real axis: no continuous equivalent"
    return f"  {s:.6g}  wn {wn:.6g}  zeta {zeta:.4g}"


@app.command()
def linearize(
    model_file: Annotated[Path, typer.Argument(metavar="MODEL", help="Model file (JSON).")],
    at: Annotated[
        str | None,
        typer.Option("--at", help="Operating state x0, comma-separated (default: the rest state)."),
    ] = None,
    u0: Annotated[
        str | None,
        typer.Option("--u0", help="Operating input, comma-separated, user units (default 0)."),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Print A, B, C, D at an operating point, the poles and, in discrete time, their
    continuous equivalents with natural frequency and damping.

    Examples:

    \b
      taylorid linearize model.json
      taylorid linearize io.json --u0 0.5 --json
    """
    from ..files._persistence import load_model

    model = load_model(model_file)
    system = model.system_
    u = _numbers(u0, "--u0", system.n_inputs)
    x = _numbers(at, "--at", system.n_states)
    lin = system.linearize(x, u)
    poles = lin.poles()
    payload: dict[str, Any] = {
        "A": lin.A,
        "B": lin.B,
        "C": lin.C,
        "D": lin.D,
        "x0": lin.x0,
        "u0": lin.u0,
        "dt": lin.dt,
        "time": lin.time,
        "states": system.state_names,
        "inputs": system.input_names,
        "outputs": system.output_names,
        "poles": {"real": poles.real, "imag": poles.imag},
    }
    if lin.time == "continuous":
        where = "continuous time"
    else:
        where = "discrete time, " + (
            "sample time not recorded" if lin.dt is None else f"dt = {lin.dt:g}"
        )
    lines = [f"linearised at x0 = {np.round(lin.x0, 6).tolist()}, u0 = {lin.u0.tolist()} ({where})"]
    lines.append(_units(system))
    payload["units"] = lines[-1]
    lines += [_matrix(k, getattr(lin, k)) for k in ("A", "B", "C", "D")]
    lines.append("poles: " + ", ".join(f"{p:.6g}" for p in poles))
    if lin.dt is not None:
        s, wn, zeta = continuous_poles(poles, lin.dt)
        payload["continuous_poles"] = {"real": s.real, "imag": s.imag}
        payload["natural_frequency"], payload["damping"] = wn, zeta
        lines.append("continuous equivalents (log(z)/dt), natural frequency [rad/s], damping:")
        lines += [
            _continuous_line(z, p, w, d) for z, p, w, d in zip(poles, s, wn, zeta, strict=True)
        ]
    elif lin.time == "continuous":
        wn = np.abs(poles)
        zeta = np.where(wn > 0, -poles.real / np.where(wn > 0, wn, 1), np.nan)
        payload["natural_frequency"], payload["damping"] = wn, zeta
        lines += [f"  wn {w:.6g}  zeta {d:.4g}" for w, d in zip(wn, zeta, strict=True)]
    emit(payload, as_json, "\n".join(lines))
