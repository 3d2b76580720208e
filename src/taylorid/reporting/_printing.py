r"""A fitted `TaylorModel`'s equations as text (with standard errors and the
contribution filter), LaTeX or a Python module (through its `TaylorSystem`'s
renderer), and its coefficient table.

One term filter (`shown_terms`: zero, ``tol`` and ``min_contribution``) and
one left-hand-side rule (`lhs`: ``x'`` in continuous time, ``x[k+1]`` in
discrete time, the output's name for ``g``) serve every format.

Names are data, never code: the Python module refers to variables by index
(``z[0]``) and writes names only as ``repr`` literals inside comments, so a
name holding a line break cannot end a comment; LaTeX names go through
`latex_text`, which escapes every character TeX would act on (``\input``,
``\write18``, ``$``, ``#``, ...).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..dynamics._equations import latex_text
from ..exceptions import DataError
from ..utils._validation import check_is_fitted

__all__ = [
    "EquationsMixin",
    "coefficient_table",
    "equations",
    "export_equations",
    "latex_text",
    "lhs",
    "shown_terms",
]


def format_coef(c: float, precision: int) -> str:
    """``|c|`` fixed-point between 1e-3 and 1e5, else in exponent form."""
    a = abs(c)
    if a == 0 or 1e-3 <= a < 1e5:
        return f"{a:.{precision}f}"
    return f"{a:.{precision}e}"


def lhs(model: Any, row: int, style: str = "text") -> str:
    """The left-hand side of equation ``row`` (states first, then outputs).

    ``x'`` (``\\dot{x}``) in continuous time, ``x[k+1]`` in discrete time, the
    output's own name for ``g``.
    """
    n = model.n_states_
    if row >= n:
        name = model.output_names_[row - n]
        return latex_text(name) if style == "latex" else name
    name = model.state_names_[row]
    if style == "latex":
        base = latex_text(name)
        return base + "[k+1]" if model.time == "discrete" else "\\dot{" + base + "}"
    return f"{name}[k+1]" if model.time == "discrete" else f"{name}'"


def _blocks(model: Any) -> list[tuple[np.ndarray, np.ndarray | None, int]]:
    out = [(model.coef_, model.coef_stderr_, 0)]
    if model.coef_output_ is not None:
        out.append((model.coef_output_, model.coef_output_stderr_, model.n_states_))
    return out


def shown_terms(
    model: Any, coef: np.ndarray, row: int, tol: float = 0.0, min_contribution: float = 0.0
) -> np.ndarray:
    """Which coefficients of equation ``row`` to print.

    Nonzero, above ``tol`` in absolute value, and contributing at least
    ``min_contribution`` of the equation's RMS (``|c_j| rms(theta_j)``).
    """
    floor = min_contribution * model.target_rms_[row]
    return (coef != 0) & (np.abs(coef) > tol) & (np.abs(coef) * model.column_rms_ >= floor)


def equations(
    model: Any,
    precision: int = 4,
    *,
    uncertainty: bool = False,
    tol: float = 0.0,
    min_contribution: float = 0.0,
) -> str:
    """One readable line per state (and output), e.g. ``x1' = 1.0000 x2``."""
    if uncertainty and model.coef_stderr_ is None:
        raise ValueError(
            "Standard errors need a least-squares fit with more samples than coefficients."
        )
    lines = []
    for coef, se, offset in _blocks(model):
        for i in range(coef.shape[0]):
            keep = shown_terms(model, coef[i], offset + i, tol, min_contribution)
            terms = []
            for j in np.flatnonzero(keep):
                c = coef[i, j]
                body = format_coef(c, precision)
                if uncertainty:
                    body = f"({body} ± {format_coef(se[i, j], precision)})"
                feat = model.feature_names_[j]
                terms.append(("-" if c < 0 else "+", body if feat == "1" else f"{body} {feat}"))
            if not terms:
                rhs = "0"
            else:
                rhs = ("-" if terms[0][0] == "-" else "") + terms[0][1]
                rhs += "".join(f" {s} {tm}" for s, tm in terms[1:])
            lines.append(f"{lhs(model, offset + i)} = {rhs}")
    return "\n".join(lines)


def coefficient_table(model: Any) -> list[dict[str, Any]]:
    """Rows ``{equation, term, coef, stderr, ci95_low, ci95_high}`` of every coefficient."""
    rows = []
    for coef, se, offset in _blocks(model):
        for i in range(coef.shape[0]):
            for j, feat in enumerate(model.feature_names_):
                s = float(se[i, j]) if se is not None else math.nan
                rows.append(
                    {
                        "equation": lhs(model, offset + i),
                        "term": feat,
                        "coef": float(coef[i, j]),
                        "stderr": s,
                        "ci95_low": float(coef[i, j] - 1.96 * s),
                        "ci95_high": float(coef[i, j] + 1.96 * s),
                    }
                )
    return rows


def export_equations(
    model: Any, kind: str, precision: int = 4, min_contribution: float = 0.0
) -> str:
    """The equations of a fitted `TaylorModel` as ``kind`` ``"latex"``, ``"python"`` or ``"c"``.

    Its ``system_``'s renderer (`TaylorSystem.equations`), showing the terms that
    `shown_terms` keeps at ``min_contribution``.
    """
    support = model.support_

    def shown(row: int, coef: np.ndarray) -> np.ndarray:
        keep = np.zeros(coef.shape, dtype=bool)
        keep[support] = shown_terms(model, coef[support], row, 0.0, min_contribution)
        return keep

    return model.system_.equations(kind, precision, shown=shown)


class EquationsMixin:
    """``equations`` and ``coefficient_table`` for a fitted `TaylorModel`."""

    def report(self, data: Any, path: Any, **options: Any) -> Any:
        """Write the HTML report of this model on ``data`` (`taylorid.report`)."""
        from ._report import report

        return report(self, data, path, **options)

    def equations(
        self,
        precision: int = 4,
        *,
        uncertainty: bool = False,
        tol: float = 0.0,
        min_contribution: float = 0.0,
    ) -> str:
        """One readable line per state (and output), e.g. ``x1' = 1.0000 x2``.

        Parameters
        ----------
        precision : int
            Digits after the decimal point.
        uncertainty : bool
            Show ``± standard error`` after each coefficient (least squares only).
        tol : float
            Hide terms whose coefficient has absolute value <= ``tol``.
        min_contribution : float
            Hide terms whose RMS contribution over the fitted data,
            ``|c_j| rms(theta_j)``, is below this fraction of the RMS of the
            equation's left-hand side (e.g. ``1e-3``: terms under 0.1 %).
        """
        check_is_fitted(self)
        try:
            return equations(
                self, precision, uncertainty=uncertainty, tol=tol, min_contribution=min_contribution
            )
        except ValueError as exc:
            raise DataError(str(exc)) from None

    def coefficient_table(self) -> list[dict[str, Any]]:
        """Rows ``{equation, term, coef, stderr, ci95_low, ci95_high}`` of every coefficient."""
        check_is_fitted(self)
        return coefficient_table(self)
