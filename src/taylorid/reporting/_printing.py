r"""A fitted `TaylorModel`'s equations as text, LaTeX or a Python module, and its
coefficient table.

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

from ..exceptions import DataError
from ..utils._validation import check_is_fitted

__all__ = [
    "EquationsMixin",
    "coefficient_table",
    "equations",
    "export_equations",
    "io_equations",
    "latex_text",
    "lhs",
    "shown_terms",
]

_TEX = {
    "\\": r"\textbackslash{}",
    "{": r"\{",
    "}": r"\}",
    "$": r"\$",
    "&": r"\&",
    "#": r"\#",
    "%": r"\%",
    "_": r"\_",
    "^": r"\textasciicircum{}",
    "~": r"\textasciitilde{}",
}


def latex_text(name: str) -> str:
    r"""``name`` as LaTeX math: ``\text{...}`` with TeX's special characters escaped.

    Control characters are dropped.

    Examples
    --------
    >>> print(latex_text("x_1"))
    \text{x\_1}
    >>> print(latex_text(r"\input{/etc/passwd}"))
    \text{\textbackslash{}input\{/etc/passwd\}}
    """
    body = "".join(_TEX.get(c, c) for c in name if c.isprintable())
    return "\\text{" + body + "}"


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


def io_equations(model: Any, precision: int = 4, tol: float = 0.0) -> str:
    """A `TaylorIOModel`'s equations in scaled variables (``u~``, ``y~``), then the scaling."""
    lines = []
    if model.structure == "lagged":
        for j, nm in enumerate(model.output_names_):
            lines.append(
                f"{nm}~[k] = " + _poly(model.coef_[j], model.feature_names_, precision, tol)
            )
    else:
        lhs = "[k+1]" if model.time == "discrete" else "'"
        arg = "[k]" if model.time == "discrete" else ""
        for i, nm in enumerate(model.state_names_):
            lines.append(
                f"{nm}{lhs} = "
                + _poly(model.coef_[i], _at(model.feature_names_, arg), precision, tol)
            )
        for j, nm in enumerate(model.output_names_):
            lines.append(
                f"{nm}~{arg} = "
                + _poly(
                    model.coef_output_[j], _at(model.output_feature_names_, arg), precision, tol
                )
            )
    for nm, mu, sd in zip(model.input_names_, model.u_mean_, model.u_std_, strict=True):
        lines.append(f"{nm}~ = ({nm} {'-' if mu >= 0 else '+'} {abs(mu):.6g}) / {sd:.6g}")
    for nm, mu, sd in zip(model.output_names_, model.y_mean_, model.y_std_, strict=True):
        lines.append(f"{nm} = {mu:.6g} + {sd:.6g} {nm}~")
    return "\n".join(lines)


def _at(features: list[str], arg: str) -> list[str]:
    """Append the time index to every variable of every feature name."""
    if not arg:
        return features
    return [
        " ".join(v.replace("^", arg + "^", 1) if "^" in v else v + arg for v in f.split(" "))
        if f != "1"
        else f
        for f in features
    ]


def _poly(coef: np.ndarray, names: list[str], precision: int, tol: float) -> str:
    terms = []
    for c, nm in zip(coef, names, strict=True):
        if c == 0 or abs(c) <= tol:
            continue
        sign = "-" if c < 0 else "+"
        body = f"{abs(c):.{precision}f}" + ("" if nm == "1" else f" {nm}")
        terms.append((sign, body))
    if not terms:
        return "0"
    first = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    return " ".join([first] + [f"{s} {b}" for s, b in terms[1:]])


def export_equations(
    model: Any, kind: str, precision: int = 4, min_contribution: float = 0.0
) -> str:
    """The equations of ``model`` as ``kind`` ``"latex"`` (an aligned block) or ``"python"``."""
    names = model.state_names_ + model.input_names_
    lib = model.library_
    rows = [r for r, keep in zip(lib.powers_, model.support_, strict=False) if keep]
    terms = [
        t
        for t, keep in zip(lib.terms_, model.support_[lib.powers_.shape[0] :], strict=True)
        if keep
    ]
    if any(t is None for t in terms):
        raise ValueError("cannot export an unregistered extra term.")

    def mono(r: np.ndarray) -> str:
        if kind == "python":
            parts = [f"z[{i}]" + (f"**{e}" if e > 1 else "") for i, e in enumerate(r) if e]
            return "*".join(parts) or "1.0"
        parts = []
        for i, e in enumerate(r):
            if e:
                parts.append(latex_text(names[i]) + (f"^{{{e}}}" if e > 1 else ""))
        return " ".join(parts) or "1"

    def extra(tm: Any) -> str:
        v = f"z[{tm.var}]" if kind == "python" else latex_text(names[tm.var])
        if kind == "python":
            return {
                "sign": f"np.sign({v})",
                "abs": f"np.abs({v})",
                "abs_times": f"{v}*np.abs({v})",
                "tanh": f"np.tanh({v}/{_py_float(tm.scale)})",
                "sin": f"np.sin({v}/{_py_float(tm.scale)})",
                "cos": f"np.cos({v}/{_py_float(tm.scale)})",
            }[tm.kind]
        return tm.label([latex_text(nm) for nm in names])

    feats = [mono(r) for r in rows] + [extra(tm) for tm in terms]
    n = model.n_states_
    if kind == "python":
        lines = [
            "import numpy as np",
            "",
            "",
            "def f(t, x, u):",
            f'    """{"x[k+1]" if model.time == "discrete" else "dx/dt"} of the taylorid model."""',
            f"    # x = {tuple(model.state_names_)!r}, u = {tuple(model.input_names_)!r}",
            "    z = np.concatenate([np.atleast_1d(x), np.atleast_1d(u)]).astype(float)",
            "    return np.array([",
        ]

        def py_expr(coef: np.ndarray, row: int) -> str:
            keep = shown_terms(model, coef, row, 0.0, min_contribution)
            parts = [f"({_py_float(coef[j])})*{feats[j]}" for j in np.flatnonzero(keep)]
            return " + ".join(parts) or "0.0"

        for i in range(n):
            lines.append(f"        {py_expr(model.coef_[i], i)},  # {model.state_names_[i]!r}")
        lines.append("    ])")
        if model.coef_output_ is not None:
            lines += [
                "",
                "",
                "def g(t, x, u):",
                "    z = np.concatenate([np.atleast_1d(x), np.atleast_1d(u)]).astype(float)",
                "    return np.array([",
            ]
            for i in range(model.n_outputs_):
                expr = py_expr(model.coef_output_[i], n + i)
                lines.append(f"        {expr},  # {model.output_names_[i]!r}")
            lines.append("    ])")
        return "\n".join(lines)
    out = ["\\begin{aligned}"]
    for coef, _, offset in _blocks(model):
        for i in range(coef.shape[0]):
            keep = shown_terms(model, coef[i], offset + i, 0.0, min_contribution)
            terms_tex = []
            for j in np.flatnonzero(keep):
                c, ft = coef[i, j], feats[j]
                mag = f"{abs(c):.{precision}g}"
                terms_tex.append(
                    ("- " if c < 0 else "+ ") + (mag if ft == "1" else f"{mag}\\,{ft}")
                )
            rhs = " ".join(terms_tex).lstrip("+ ") if terms_tex else "0"
            out.append(f"{lhs(model, offset + i, 'latex')} &= {rhs} \\\\")
    out.append("\\end{aligned}")
    return "\n".join(out)


def _py_float(c: float) -> str:
    """A float as a Python expression: ``repr`` for finite values, ``float('nan')`` else."""
    c = float(c)
    return repr(c) if np.isfinite(c) else f"float({str(c)!r})"


class EquationsMixin:
    """``equations`` and ``coefficient_table`` for a fitted `TaylorModel`."""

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
