r"""A fitted `TaylorModel`'s equations as LaTeX or as a Python module with ``f`` and ``g``.

What ``taylorid equations --format latex|python`` prints. Terms below
``min_contribution`` of an equation's RMS are left out, as in
`TaylorModel.equations`.

Names are data, never code: the Python module refers to variables by index
(``z[0]``) and writes names only as ``repr`` literals inside comments and
tuples, so a name holding a line break cannot end a comment; LaTeX names go
through `latex_text`, which escapes every character TeX would act on
(``\input``, ``\write18``, ``$``, ``#``, ...).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["export_equations", "latex_text"]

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

    def shown(coef: np.ndarray, row: int) -> np.ndarray:
        floor = min_contribution * model.target_rms_[row]
        return (coef != 0) & (np.abs(coef) * model.column_rms_ >= floor)

    blocks = [(model.coef_, list(model.state_names_), True, 0)]
    if model.coef_output_ is not None:
        blocks.append((model.coef_output_, model.output_names_, False, n))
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
            keep = shown(coef, row)
            parts = [
                f"({_py_float(c)})*{ft}" for c, ft, k in zip(coef, feats, keep, strict=True) if k
            ]
            return " + ".join(parts) or "0.0"

        for i in range(model.n_states_):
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
    for coef, lhs_names, is_state, offset in blocks:
        for i, nm in enumerate(lhs_names):
            keep = shown(coef[i], offset + i)
            base = latex_text(nm)
            lhs = (
                (base + "[k+1]" if model.time == "discrete" else "\\dot{" + base + "}")
                if is_state
                else base
            )
            terms_tex = []
            for c, ft, k in zip(coef[i], feats, keep, strict=True):
                if not k:
                    continue
                mag = f"{abs(c):.{precision}g}"
                terms_tex.append(
                    ("- " if c < 0 else "+ ") + (mag if ft == "1" else f"{mag}\\,{ft}")
                )
            rhs = " ".join(terms_tex).lstrip("+ ") if terms_tex else "0"
            out.append(f"{lhs} &= {rhs} \\\\")
    out.append("\\end{aligned}")
    return "\n".join(out)


def _py_float(c: float) -> str:
    """A float as a Python expression: ``repr`` for finite values, ``float('nan')`` else."""
    c = float(c)
    return repr(c) if np.isfinite(c) else f"float({str(c)!r})"
