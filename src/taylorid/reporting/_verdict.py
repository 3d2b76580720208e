"""What a report says in words: a verdict on each residual test and on each baseline.

`verdicts` turns the figures of a validation into sentences, each with a level
(``"ok"``, ``"note"`` or ``"warn"``), so that the top of a report tells an engineer
what the plots below will show. The thresholds are stated where they are used:

- a residual is called white when at most `WHITE_SHARE` of its lags fall outside the
  95 % band (5 % are expected of a white residual; the margin allows for the
  estimate's own spread over a few dozen lags);
- a model beats a baseline when its NRMSE is below `BEATS` times the baseline's.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["BEATS", "WHITE_SHARE", "diagnostic_rows", "verdicts"]

#: The share of lags outside the 95 % band below which a residual is called white.
WHITE_SHARE = 0.10

#: A model beats a baseline when its NRMSE is below this times the baseline's.
BEATS = 0.95


def _pct(x: float) -> str:
    return f"{100 * x:.0f} %"


def verdicts(
    names: Sequence[str],
    input_names: Sequence[str],
    rows: Sequence[dict[str, Any]],
    linear_nrmse: Sequence[float] | None,
    acf_out: np.ndarray,
    ccf_out: np.ndarray,
    lags: int,
    *,
    success: bool = True,
    floor: dict[str, Any] | None = None,
    stable: bool | None = None,
    gain_ratio: float | None = None,
) -> list[tuple[str, str]]:
    """``(level, sentence)`` for the free run, the baselines and the residual tests."""
    out: list[tuple[str, str]] = []
    if not success:
        out.append(("warn", "The free run diverged: the figures below cover the samples it ran."))
    for j, name in enumerate(names):
        r = rows[j]
        nr, fp = r["free_run_nrmse"], r["free_run_fit_percent"]
        level = "ok" if nr < BEATS else "warn"
        said = (
            f"The free run of {name} fits {fp:.1f} % (NRMSE {nr:.3g}); "
            f"predicting the mean would give 0 % (NRMSE 1)."
        )
        if nr >= BEATS:
            said += " The model does not beat the mean on this record."
        out.append((level, said))
        if linear_nrmse is not None and np.isfinite(linear_nrmse[j]):
            ln = linear_nrmse[j]
            if nr < BEATS * ln:
                out.append(
                    (
                        "ok",
                        f"It beats its own linear model on {name}: NRMSE {nr:.3g} "
                        f"against {ln:.3g} ({ln / max(nr, 1e-300):.2g} times lower).",
                    )
                )
            else:
                out.append(
                    (
                        "warn",
                        f"It does not beat its own linear model on {name} "
                        f"(NRMSE {nr:.3g} against {ln:.3g}): the nonlinear "
                        f"terms do not pay on this record; the linear model "
                        f"is the simpler choice.",
                    )
                )
        a = float(acf_out[j])
        if a <= WHITE_SHARE:
            out.append(
                (
                    "ok",
                    f"The one-step residual of {name} is white: {_pct(a)} of "
                    f"lags 1 to {lags} fall outside the 95 % band (5 % expected).",
                )
            )
        else:
            out.append(
                (
                    "note",
                    f"The one-step residual of {name} is not white: {_pct(a)} "
                    f"of lags 1 to {lags} fall outside the 95 % band (5 % "
                    f"expected). Either the noise is coloured, which an "
                    f"output-error model leaves in its residual and which "
                    f"does not harm its simulation, or dynamics are missing; "
                    f"the error spectrum below tells them apart (a broad "
                    f"floor is noise, a peak is dynamics).",
                )
            )
        for i, uname in enumerate(input_names):
            c = float(ccf_out[i, j])
            if c <= WHITE_SHARE:
                out.append(
                    (
                        "ok",
                        f"The residual of {name} is uncorrelated with {uname} "
                        f"({_pct(c)} of lags -{lags} to {lags} outside the band): "
                        f"the model explains the input's effect.",
                    )
                )
            else:
                out.append(
                    (
                        "warn",
                        f"The residual of {name} is correlated with {uname} "
                        f"({_pct(c)} of lags -{lags} to {lags} outside the "
                        f"band): part of the input's effect is not explained; "
                        f"more states or a higher degree may capture it.",
                    )
                )
    if floor is not None and floor.get("beaten") is False:
        out.append(
            (
                "warn",
                f"On the estimation record's held-out blocks the model did not "
                f"beat the floor: held-out MSE {floor.get('model', np.nan):.4g} "
                f"against the mean's {floor.get('mean', np.nan):.4g} and the "
                f"ARX's {floor.get('arx', {}).get('held_out_mse', np.nan):.4g}.",
            )
        )
    if stable is not None:
        out.append(
            ("ok", "The linearisation at rest is stable.")
            if stable
            else (
                "warn",
                "The linearisation at rest is unstable: a pole lies outside "
                "the stability region (see the pole-zero map).",
            )
        )
    if gain_ratio is not None and np.isfinite(gain_ratio):
        level = "ok" if gain_ratio < 2 else "note"
        out.append(
            (
                level,
                f"Where the data's coherence exceeds 0.5, the linearisation's gain "
                f"is within a factor {gain_ratio:.3g} of the data's frequency "
                f"response (median); a nonlinear system's best linear "
                f"approximation at its operating amplitude can differ from its "
                f"linearisation at rest.",
            )
        )
    return out


def _value(v: Any) -> str:
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, float | np.floating):
        return f"{float(v):.4g}"
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, list | tuple):
        if len(v) > 12:
            vals = np.asarray([x for x in v if isinstance(x, int | float)], dtype=float)
            if vals.size:
                return f"{len(v)} values from {vals.min():.4g} to {vals.max():.4g}"
        return ", ".join(_value(x) for x in v)
    if v is None:
        return "-"
    return str(v)


def diagnostic_rows(d: Any, prefix: str = "") -> list[tuple[str, str]]:
    """``(name, value)`` rows of a nested diagnostics mapping: dotted names, never a dict printed.

    A mapping of plain values is one row (``1: 0.60, 2: 0.0063``); lists of
    mappings (a candidate's stages) are numbered: ``stages 1 / window``.
    """
    rows: list[tuple[str, str]] = []
    if isinstance(d, dict):
        for k, v in d.items():
            name = f"{prefix}{k}" if not prefix else f"{prefix} / {k}"
            if isinstance(v, dict) and v and all(_scalar(x) for x in v.values()):
                rows.append((name, ", ".join(f"{a}: {_value(b)}" for a, b in v.items())))
            elif isinstance(v, dict) and v:
                rows += diagnostic_rows(v, name)
            elif isinstance(v, list | tuple) and v and all(isinstance(x, dict) for x in v):
                for i, x in enumerate(v):
                    rows += diagnostic_rows(x, f"{name} {i + 1}")
            else:
                rows.append((name, _value(v)))
    else:
        rows.append((prefix, _value(d)))
    return rows


def _scalar(v: Any) -> bool:
    return v is None or isinstance(v, bool | int | float | str | np.generic)
