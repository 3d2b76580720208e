r"""A `TaylorSystem`'s equations as text, LaTeX or a Python module: one renderer, every kind.

The rows of the structure's coefficient matrices over the names of the basis columns,
with the left-hand side its sampling gives (``x'`` or ``x[k+1]``). Latent systems work
in scaled coordinates: their inputs and outputs carry a ``~`` (``u~ = (u - mean) /
std``) and the scaling is written out, in the Python module as code, so ``f`` and ``g``
take and give the user's units.

Names are data, never code: the Python module refers to variables by index
(``z[0]``) and writes names only as ``repr`` literals inside comments; LaTeX
names go through `latex_text`, which escapes every character TeX would act on.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from ..basis._terms import get_term_kind
from ..exceptions import DataError

__all__ = [
    "FORMATS",
    "branch_variables",
    "c_string",
    "column_names",
    "equation_lines",
    "equation_rows",
    "latex_text",
    "render_equations",
    "scaling_lines",
]

FORMATS = ("text", "latex", "python", "c")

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
    r"""``name`` as LaTeX math: ``\text{...}`` with TeX's special characters escaped;
    control characters are dropped.

    Examples
    --------
    >>> print(latex_text("x_1"))
    \text{x\_1}
    >>> print(latex_text(r"\input{/etc/passwd}"))
    \text{\textbackslash{}input\{/etc/passwd\}}
    """
    body = "".join(_TEX.get(c, c) for c in name if c.isprintable())
    return "\\text{" + body + "}"


def _py_float(c: float) -> str:
    """A float as a Python expression: ``repr`` for finite values, ``float('nan')`` else."""
    c = float(c)
    return repr(c) if np.isfinite(c) else f"float({str(c)!r})"


def _scaled(system: Any) -> bool:
    return system.kind == "latent"


def _variables(system: Any) -> tuple[list[str], list[str]]:
    """Names of the state and input variables as the equations write them."""
    tilde = "~" if _scaled(system) else ""
    return list(system.state_names), [f"{nm}{tilde}" for nm in system.input_names]


def equation_lines(system: Any) -> list[tuple[str, np.ndarray, Any, int]]:
    """``(left-hand side, coefficient row, library, equation index)`` of every equation,
    from the structure's own rows (`Structure.equation_rows`: the branches' weights and a
    hysteresis' update last in each state's row)."""
    xs, _ = _variables(system)
    discrete = system.time == "discrete"
    tilde = "~" if _scaled(system) else ""
    arg = "[k]" if discrete and _scaled(system) else ""
    out = []
    for role, coef, lib, i in system.structure.equation_rows(system.theta):
        if role == "lagged":
            out.append((f"{system.output_names[i]}~[k]", coef, lib, i))
        elif role == "state":
            out.append((f"{xs[i]}[k+1]" if discrete else f"{xs[i]}'", coef, lib, i))
        elif system.output_equation:
            out.append((f"{system.output_names[i - len(xs)]}{tilde}{arg}", coef, lib, i))
    return out


def _bases(system: Any) -> tuple[Any, Any]:
    """The basis of the state equations (the one branches enter) and of the outputs'."""
    rows = system.structure.equation_rows(system.theta)
    return rows[0][2], rows[-1][2]


def equation_rows(system: Any) -> list[tuple[str, str, float]]:
    """``(left-hand side, term, coefficient)`` of every nonzero coefficient, equations in order."""
    out = []
    for lhs, coef, lib, _ in equation_lines(system):
        names = column_names(system, lib)
        out += [(lhs, names[j], float(coef[j])) for j in np.flatnonzero(coef)]
    return out


def column_names(system: Any, lib: Any) -> list[str]:
    xs, us = _variables(system)
    if system.is_lagged:
        names = lib.get_feature_names(branch_variables(system))
        return names + _branch_names(system, lib, "text")
    names = xs + us
    return lib.get_feature_names(names[: lib.n_features_in_]) + _branch_names(system, lib, "text")


def branch_variables(system: Any, arg: str = "") -> list[str]:
    """The variables a branch's direction weighs: ``[x, u]`` (at ``arg``), or the lags'."""
    s, (xs, us) = system.structure, _variables(system)
    if system.is_lagged:
        return s.regressor_names([f"{nm}~" for nm in system.output_names], us)
    return _at(xs + us, arg)


#: Each term kind's form in Python and C, of its argument ``{a}``: extra terms and branches.
_KIND_FORMS = {
    "python": {"sign": "np.sign({a})", "abs": "np.abs({a})", "abs_times": "{a}*np.abs({a})",
               "tanh": "np.tanh({a})", "sin": "np.sin({a})", "cos": "np.cos({a})",
               "softplus": "np.logaddexp(0.0, {a})"},
    "c": {"sign": "(double)(({a} > 0) - ({a} < 0))", "abs": "fabs({a})",
          "abs_times": "{a}*fabs({a})", "tanh": "tanh({a})", "sin": "sin({a})",
          "cos": "cos({a})", "softplus": "(0.5*(({a}) + fabs({a})) + log(1.0 + exp(-fabs({a}))))"},
}  # fmt: skip


def _kind_form(kind: str, a: str, lang: str) -> str:
    """Term kind ``kind`` of the argument expression ``a`` in ``lang`` ("python" or "c")."""
    forms = _KIND_FORMS[lang]
    if kind not in forms:
        what = "Python" if lang == "python" else "C"
        raise DataError(f"term kind {kind!r} has no {what} form to export.")
    return forms[kind].format(a=a)


def _term_argument(term: Any, number: Any) -> str:
    """An extra term's argument: its variable, over its scale for a scaled kind."""
    v = f"z[{term.var}]"
    return f"{v}/{number(term.scale)}" if get_term_kind(term.kind).scaled else v


def _branch_names(system: Any, lib: Any, kind: str) -> list[str]:
    """The branches' names as ``f``'s last features (none for other structures or ``g``)."""
    s = system.structure
    if lib is not _bases(system)[0]:  # the rows branches enter
        return []
    form = {"text": "h{}", "latex": "h_{{{}}}", "python": "h[{}]", "c": "h[{}]"}[kind]
    kinds = s.branch_kinds
    out = [form.format(k + 1 if kind in ("text", "latex") else k) for k in range(len(kinds))]
    return out + ([r"\eta" if kind == "latex" else "eta"] if s.has_hysteresis else [])


def _branch_code(system: Any, kind: str) -> list[str]:
    """Lines computing the branches ``h`` from ``z`` in Python or C (none without branches)."""
    s = system.structure
    eta = _eta_code(system, kind) if s.has_hysteresis else []
    if not s.branch_kinds:
        return eta
    _, V, b = s.branches(system.theta)
    num = _py_float if kind == "python" else _c_double
    values = []
    for k, name in enumerate(s.kinds):
        a = " + ".join([f"({num(V[j, k])})*z[{j}]" for j in np.flatnonzero(V[:, k])]
                       + [f"({num(b[k])})"])  # fmt: skip
        bare = name == "abs_times"  # the one branch form that writes its argument bare
        values.append(_kind_form(name, f"({a})" if bare else a, kind))
    if kind == "python":
        return ["    h = np.array([", *[f"        {v}," for v in values], "    ])", *eta]
    return [f"    double h[{s.r}];", *[f"    h[{k}] = {v};" for k, v in enumerate(values)], *eta]


def _eta_code(system: Any, kind: str) -> list[str]:
    """Lines computing a `HystereticStructure`'s drive ``v``, loop rate ``a`` and update
    ``eta`` (``phi(a) eta`` in discrete time) in Python or C."""
    s = system.structure
    c, beta, gamma = s.hysteresis(system.theta)
    py = kind == "python"
    num, absf, exp1 = (_py_float, "abs", "np.expm1") if py else (_c_double, "fabs", "expm1")
    drive = " + ".join(f"({num(c[j])})*z[{j}]" for j in np.flatnonzero(c)) or num(0.0)
    zi = f"z[{s.n - 1}]"
    sign = f"np.sign({zi})" if py else f"(double)(({zi} > 0) - ({zi} < 0))"
    a = f"({num(beta)})*{absf}(v) + ({num(gamma)})*v*{sign}"
    eta = f"v - a*{zi}"
    if not s.continuous:  # the loop's exact step over a sample: phi(a) = (1 - exp(-a)) / a
        phi = f"(-{exp1}(-a)/a if {absf}(a) > 1e-12 else 1.0)" if py else (
            f"({absf}(a) > 1e-12 ? -{exp1}(-a)/a : 1.0)")  # fmt: skip
        eta = f"{phi}*({eta})"
    if py:
        return [f"    v = {drive}", f"    a = {a}", f"    eta = {eta}"]
    return [f"    double v = {drive};", f"    double a = {a};", f"    double eta = {eta};"]


def _branch_lines(system: Any, names: list[str], precision: int, latex: bool) -> list[str]:
    """Each branch's definition, ``h1 = tanh(0.5 x1[k] - 0.2 u~[k] + 0.1)``, as text or LaTeX."""
    s = system.structure
    eta = [s.hysteresis_label(system.theta, names, precision)] if s.has_hysteresis else []
    if latex and eta:  # eta, a and v: an aligned line each
        parts = s.hysteresis_parts(system.theta, names, precision)
        symbol = {"eta": "\\eta"}
        eta = [f"{symbol.get(k, k)} &= {latex_text(v)} \\\\" for k, v in parts]
    if not s.branch_kinds:
        return eta
    if not latex:
        return s.branch_labels(system.theta, names, precision) + eta
    out = []
    lines = s.branch_labels(system.theta, [latex_text(nm) for nm in names], precision)
    for k, (kind, line) in enumerate(zip(s.kinds, lines, strict=True)):
        arg = line.split(" = ", 1)[1][len(kind) + 1 : -1]
        forms = {"abs": f"\\left|{arg}\\right|", "abs_times": f"({arg})\\left|{arg}\\right|",
                 "softplus": f"\\operatorname{{softplus}}({arg})"}  # fmt: skip
        rhs = forms.get(kind, "\\" + kind + f"({arg})")
        out.append(f"h_{{{k + 1}}} &= {rhs} \\\\")
    return out + eta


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


def _poly(
    coef: np.ndarray, names: list[str], precision: int, tol: float, scaled: bool = False
) -> str:
    """``c1 name1 + c2 name2 ...`` with ``precision`` decimals.

    A coefficient that rounds to zero there is left out in scaled coordinates
    (its variables are of order one: the term is below the last digit shown),
    and shown to ``precision`` significant digits in user units, where a small
    coefficient can weigh a large variable.
    """
    terms = []
    for c, nm in zip(coef, names, strict=True):
        if c == 0 or abs(c) <= tol:
            continue
        sign = "-" if c < 0 else "+"
        value = f"{abs(c):.{precision}f}"
        if not value.strip("0."):
            if scaled:
                continue
            value = f"{abs(c):.{max(precision, 1)}g}"
        body = value + ("" if nm == "1" else f" {nm}")
        terms.append((sign, body))
    if not terms:
        return "0"
    first = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    return " ".join([first] + [f"{s} {b}" for s, b in terms[1:]])


def scaling_lines(system: Any) -> list[str]:
    if not _scaled(system):
        return []
    lines = []
    for nm, mu, sd in zip(system.input_names, system.u_offset, system.u_scale, strict=True):
        lines.append(f"{nm}~ = ({nm} {'-' if mu >= 0 else '+'} {abs(mu):.6g}) / {sd:.6g}")
    for nm, mu, sd in zip(system.output_names, system.y_offset, system.y_scale, strict=True):
        lines.append(f"{nm} = {mu:.6g} + {sd:.6g} {nm}~")
    return lines


def _text(system: Any, precision: int, tol: float) -> str:
    arg = "[k]" if system.time == "discrete" and not system.is_lagged else ""
    if not _scaled(system):
        arg = ""
    lines = []
    for lhs, coef, lib, _ in equation_lines(system):
        names = column_names(system, lib)
        poly = _poly(coef, _at(names, arg), precision, tol, _scaled(system))
        lines.append(f"{lhs} = {poly}")
    lines += _branch_lines(system, branch_variables(system, arg), precision, latex=False)
    return "\n".join(lines + scaling_lines(system))


def _monomial(powers: np.ndarray, names: list[str], kind: str) -> str:
    if kind == "python":
        parts = [f"z[{i}]" + (f"**{e}" if e > 1 else "") for i, e in enumerate(powers) if e]
        return "*".join(parts) or "1.0"
    parts = [
        latex_text(names[i]) + (f"^{{{e}}}" if e > 1 else "") for i, e in enumerate(powers) if e
    ]
    return " ".join(parts) or "1"


def _extra(term: Any, names: list[str], kind: str) -> str:
    if term is None:
        raise DataError("cannot export an unregistered extra term (a plain Python callable).")
    if kind == "python":
        return _kind_form(term.kind, _term_argument(term, _py_float), "python")
    return term.label([latex_text(nm) for nm in names])


def _features(lib: Any, names: list[str], kind: str) -> list[str]:
    return [_monomial(r, names, kind) for r in lib.powers_] + [
        _extra(t, names, kind) for t in lib.terms_
    ]


def _latex_lhs(system: Any, row: int) -> str:
    n = system.n_states
    if row >= n:
        name = system.output_names[row - n]
        return latex_text(name) + (r"^{\sim}" if _scaled(system) else "")
    base = latex_text(system.state_names[row])
    return base + "[k+1]" if system.time == "discrete" else "\\dot{" + base + "}"


def _kept(coef: np.ndarray, row: int, shown: Any) -> np.ndarray:
    """Indices of the coefficients of equation ``row`` to write (nonzero, or as ``shown`` says)."""
    return np.flatnonzero((coef != 0) if shown is None else shown(row, coef))


def _latex(system: Any, precision: int, shown: Any) -> str:
    xs, us = _variables(system)
    names = xs + us
    out = ["\\begin{aligned}"]
    for _, coef, lib, row in equation_lines(system):
        feats = _features(lib, names[: lib.n_features_in_], "latex")
        feats += _branch_names(system, lib, "latex")
        terms = []
        for j in _kept(coef, row, shown):
            c, ft = coef[j], feats[j]
            mag = f"{abs(c):.{precision}g}"
            terms.append(("- " if c < 0 else "+ ") + (mag if ft == "1" else f"{mag}\\,{ft}"))
        rhs = " ".join(terms).lstrip("+ ") if terms else "0"
        out.append(f"{_latex_lhs(system, row)} &= {rhs} \\\\")
    out += _branch_lines(system, names, precision, latex=True)
    out.append("\\end{aligned}")
    if _scaled(system):
        out.append("% " + "; ".join(scaling_lines(system)).replace("\n", " "))
    return "\n".join(out)


def _python(system: Any, shown: Any) -> str:
    lib_f, lib_g = _bases(system)
    xs, us = _variables(system)
    feats_f = _features(lib_f, xs + us, "python") + _branch_names(system, lib_f, "python")
    feats_g = _features(lib_g, (xs + us)[: lib_g.n_features_in_], "python")
    scaled = _scaled(system)
    n = system.n_states

    def expr(coef: np.ndarray, row: int, feats: list[str]) -> str:
        parts = [f"({_py_float(coef[j])})*{feats[j]}" for j in _kept(coef, row, shown)]
        return " + ".join(parts) or "0.0"

    rows = equation_lines(system)
    lines = ["import numpy as np", ""]
    if scaled:
        for nm, v in (
            ("U_MEAN", system.u_offset),
            ("U_STD", system.u_scale),
            ("Y_MEAN", system.y_offset),
            ("Y_STD", system.y_scale),
        ):
            lines.append(f"{nm} = np.array([{', '.join(_py_float(c) for c in v)}])")
        lines.append("")
    u_expr = "(np.atleast_1d(u) - U_MEAN) / U_STD" if scaled else "np.atleast_1d(u)"
    what = "x[k+1]" if system.time == "discrete" else "dx/dt"
    lines += [
        "",
        "def f(t, x, u):",
        f'    """{what} of the taylorid model."""',
        f"    # x = {tuple(system.state_names)!r}, u = {tuple(system.input_names)!r}",
        f"    z = np.concatenate([np.atleast_1d(x), {u_expr}]).astype(float)",
        *_branch_code(system, "python"),
        "    return np.array([",
    ]
    for lhs, coef, _, row in rows[:n]:
        lines.append(f"        {expr(coef, row, feats_f)},  # {lhs!r}")
    lines.append("    ])")
    if system.output_equation:
        zg = f"np.atleast_1d(x), {u_expr}" if lib_g.n_features_in_ > n else "np.atleast_1d(x)"
        lines += ["", "", "def g(t, x, u):", f"    z = np.concatenate([{zg}]).astype(float)"]
        lines.append("    return " + ("Y_MEAN + Y_STD * " if scaled else "") + "np.array([")
        for lhs, coef, _, row in rows[n:]:
            lines.append(f"        {expr(coef, row, feats_g)},  # {lhs!r}")
        lines.append("    ])")
    return "\n".join(lines)


def c_string(name: str) -> str:
    """``name`` as a C string literal: printable ASCII kept, everything else an octal escape.

    Examples
    --------
    >>> print(c_string('a"b*/'))
    "a\\042b*/"
    """
    out = []
    for byte in name.encode("utf-8"):
        ch = chr(byte)
        out.append(ch if 32 <= byte < 127 and ch not in '"\\?' else f"\\{byte:03o}")
    return '"' + "".join(out) + '"'


def _c_double(c: float) -> str:
    c = float(c)
    if np.isnan(c):
        return "NAN"
    if np.isinf(c):
        return "INFINITY" if c > 0 else "(-INFINITY)"
    return repr(c)


def _c_monomial(powers: np.ndarray) -> str:
    parts = []
    for i, e in enumerate(powers):
        parts += [f"z[{i}]"] * int(e)
    return "*".join(parts) or "1.0"


def _c_extra(term: Any) -> str:
    if term is None:
        raise DataError("cannot export an unregistered extra term (a plain Python callable).")
    return _kind_form(term.kind, _term_argument(term, _c_double), "c")


def _c(system: Any, shown: Any) -> str:
    n, m, p = system.n_states, system.n_inputs, system.n_outputs
    scaled = _scaled(system)

    def features(lib: Any) -> list[str]:
        return [_c_monomial(r) for r in lib.powers_] + [_c_extra(t) for t in lib.terms_]

    def body(coef: np.ndarray, row: int, feats: list[str]) -> str:
        parts = [f"({_c_double(coef[j])})*{feats[j]}" for j in _kept(coef, row, shown)]
        return " + ".join(parts) or "0.0"

    def array(name: str, values: Any) -> str:
        vals = ", ".join(_c_double(v) for v in values) or "0.0"
        return f"static const double {name}[{max(len(values), 1)}] = {{{vals}}};"

    def names(name: str, values: list[str]) -> str:
        items = ", ".join(c_string(v) for v in values) or '""'
        return f"static const char *const {name}[{max(len(values), 1)}] = {{{items}}};"

    what = "x[k+1]" if system.time == "discrete" else "dx/dt"
    rows = equation_lines(system)
    lines = [
        "/* A taylorid model: f gives " + what + ", g the outputs; user units in and out.",
        " * C99, no allocation, no state: compile it into a controller or an observer. */",
        "#ifndef TAYLORID_MODEL_H",
        "#define TAYLORID_MODEL_H",
        "",
        "#include <math.h>",
        "",
        f"#define TAYLORID_N_STATES {n}",
        f"#define TAYLORID_N_INPUTS {m}",
        f"#define TAYLORID_N_OUTPUTS {p}",
        f"#define TAYLORID_DISCRETE {1 if system.time == 'discrete' else 0}",
        f"#define TAYLORID_DT {_c_double(system.dt or 0.0)}",
        names("taylorid_state_names", system.state_names),
        names("taylorid_input_names", system.input_names),
        names("taylorid_output_names", system.output_names),
        array("taylorid_u_offset", system.u_offset),
        array("taylorid_u_scale", system.u_scale),
        array("taylorid_y_offset", system.y_offset),
        array("taylorid_y_scale", system.y_scale),
        "",
        "static inline void taylorid_z(const double *x, const double *u, double *z)",
        "{",
        "    int i;",
        "    for (i = 0; i < TAYLORID_N_STATES; ++i) z[i] = x[i];",
        "    for (i = 0; i < TAYLORID_N_INPUTS; ++i)",
        "        z[TAYLORID_N_STATES + i] = (u[i] - taylorid_u_offset[i]) / taylorid_u_scale[i];",
        "}",
        "",
        "static inline void taylorid_f(const double *x, const double *u, double *out)",
        "{",
        f"    double z[{n + m}];",
        "    taylorid_z(x, u, z);",
    ]
    lib_f, lib_g = _bases(system)
    feats_f = features(lib_f) + _branch_names(system, lib_f, "c")
    lines += _branch_code(system, "c")
    lines += [
        f"    out[{i}] = {body(coef, row, feats_f)};"
        for i, (_, coef, _, row) in enumerate(rows[:n])
    ]
    lines += ["    (void)z;", "}", ""]
    lines += [
        "static inline void taylorid_g(const double *x, const double *u, double *y)",
        "{",
        f"    double z[{n + m}];",
        "    taylorid_z(x, u, z);",
    ]
    if system.output_equation:
        feats_g = features(lib_g)
        for j, (_, coef, _, row) in enumerate(rows[n:]):
            value = body(coef, row, feats_g)
            lines.append(
                f"    y[{j}] = taylorid_y_offset[{j}] + taylorid_y_scale[{j}] * ({value});"
                if scaled
                else f"    y[{j}] = {value};"
            )
    else:
        lines += [f"    y[{i}] = x[{i}];" for i in range(n)]
    lines += ["    (void)z;", "}", "", "#endif /* TAYLORID_MODEL_H */"]
    return "\n".join(lines)


def _lagged(system: Any, format: str, precision: int, shown: Any) -> str:
    """The lagged form: ``g`` is the polynomial in the regressors, ``f`` shifts the window.

    The state is ``[y~[k-1..k-na], u~[k-1..]]`` in scaled coordinates; ``g`` takes
    and gives user units, ``f`` takes the user's ``u`` and returns the next window.
    """
    s = system.structure
    # the rows of Theta, then the branches' weights
    Theta = np.array([coef for _, coef, _, _ in equation_lines(system)])
    ys = [f"{nm}~" for nm in system.output_names]
    regressors = branch_variables(system)
    ny, n, m, p = s.na * s.p, s.n, s.m, s.p
    feed = bool(s.feedthrough and m and s.nb)
    if format == "latex":
        feats = _features(s.lib, regressors, "latex") + _branch_names(system, s.lib, "latex")
        out = ["\\begin{aligned}"]
        for j in range(p):
            terms = [
                ("- " if Theta[j, i] < 0 else "+ ")
                + (f"{abs(Theta[j, i]):.{precision}g}" if feats[i] == "1" else
                   f"{abs(Theta[j, i]):.{precision}g}\\,{feats[i]}")
                for i in _kept(Theta[j], j, shown)
            ]  # fmt: skip
            rhs = " ".join(terms).lstrip("+ ") if terms else "0"
            out.append(f"{latex_text(ys[j])}[k] &= {rhs} \\\\")
        out += _branch_lines(system, regressors, precision, latex=True)
        out.append("\\end{aligned}")
        out.append("% " + "; ".join(scaling_lines(system)))
        return "\n".join(out)
    kind = "python" if format == "python" else "c"
    feats = (
        [
            (_monomial(r, regressors, "python") if kind == "python" else _c_monomial(r))
            for r in s.lib.powers_
        ]
        + [
            (_extra(t, regressors, "python") if kind == "python" else _c_extra(t))
            for t in s.lib.terms_
        ]
        + _branch_names(system, s.lib, kind)
    )
    num = _py_float if kind == "python" else _c_double
    rows = [
        " + ".join(f"({num(Theta[j, i])})*{feats[i]}" for i in _kept(Theta[j], j, shown)) or "0.0"
        for j in range(p)
    ]
    if kind == "python":
        lines = ["import numpy as np", ""]
        for nm, v in (("U_MEAN", system.u_offset), ("U_STD", system.u_scale),
                      ("Y_MEAN", system.y_offset), ("Y_STD", system.y_scale)):  # fmt: skip
            lines.append(f"{nm} = np.array([{', '.join(_py_float(c) for c in v)}])")
        z = "x[:NY], us, x[NY:]" if feed else "x[:NY], x[NY:]"
        lines += [
            f"NY, N, M, P = {ny}, {n}, {m}, {p}",
            "",
            "",
            "def g(t, x, u):",
            '    """y[k] from the lag window x (scaled) and u[k] (user units)."""',
            f"    # y = {tuple(system.output_names)!r}, u = {tuple(system.input_names)!r}",
            "    x = np.atleast_1d(np.asarray(x, dtype=float))",
            "    us = (np.atleast_1d(u) - U_MEAN) / U_STD",
            f"    z = np.concatenate([{z}])",
            *_branch_code(system, "python"),
            "    return Y_MEAN + Y_STD * np.array([",
        ]
        lines += [f"        {r}," for r in rows]
        lines += [
            "    ])",
            "",
            "",
            "def f(t, x, u):",
            '    """The lag window one sample later (scaled coordinates)."""',
            "    x = np.atleast_1d(np.asarray(x, dtype=float))",
            "    us = (np.atleast_1d(u) - U_MEAN) / U_STD",
            "    ys = (g(t, x, u) - Y_MEAN) / Y_STD",
            "    parts = [ys, x[: NY - P]]",
            "    if N > NY:",
            "        parts += [us, x[NY : N - M]]",
            "    return np.concatenate(parts)",
        ]
        return "\n".join(lines)
    zc = ["    for (i = 0; i < M; ++i) z[NY + i] = us[i];"] if feed else []
    off = "M" if feed else "0"
    lines = [
        "/* A taylorid lagged (NARX) model: g gives y[k], f the next lag window. C99. */",
        "#ifndef TAYLORID_MODEL_H",
        "#define TAYLORID_MODEL_H",
        "",
        "#include <math.h>",
        "",
        f"enum {{ NY = {ny}, N = {n}, M = {m}, P = {p} }};",
        f"#define TAYLORID_N_STATES {n}",
        f"#define TAYLORID_N_INPUTS {m}",
        f"#define TAYLORID_N_OUTPUTS {p}",
        "static const double taylorid_u_offset["
        + str(max(m, 1))
        + "] = {"
        + (", ".join(_c_double(v) for v in system.u_offset) or "0.0")
        + "};",
        "static const double taylorid_u_scale["
        + str(max(m, 1))
        + "] = {"
        + (", ".join(_c_double(v) for v in system.u_scale) or "1.0")
        + "};",
        "static const double taylorid_y_offset["
        + str(p)
        + "] = {"
        + ", ".join(_c_double(v) for v in system.y_offset)
        + "};",
        "static const double taylorid_y_scale["
        + str(p)
        + "] = {"
        + ", ".join(_c_double(v) for v in system.y_scale)
        + "};",
        "",
        "static inline void taylorid_scaled_output(const double *x, const double *u, double *ys)",
        "{",
        f"    double us[{max(m, 1)}], z[{max(s.lib.n_features_in_, 1)}];",
        "    int i;",
        "    for (i = 0; i < M; ++i) us[i] = (u[i] - taylorid_u_offset[i]) / taylorid_u_scale[i];",
        "    for (i = 0; i < NY; ++i) z[i] = x[i];",
        *zc,
        f"    for (i = NY; i < N; ++i) z[i + {off}] = x[i];",
        *_branch_code(system, "c"),
    ]
    lines += [f"    ys[{j}] = {r};" for j, r in enumerate(rows)]
    lines += [
        "    (void)us;",
        "}",
        "",
        "static inline void taylorid_g(const double *x, const double *u, double *y)",
        "{",
        "    int j;",
        "    taylorid_scaled_output(x, u, y);",
        "    for (j = 0; j < P; ++j) y[j] = taylorid_y_offset[j] + taylorid_y_scale[j] * y[j];",
        "}",
        "",
        "static inline void taylorid_f(const double *x, const double *u, double *out)",
        "{",
        "    int i;",
        "    taylorid_scaled_output(x, u, out);",
        "    for (i = P; i < NY; ++i) out[i] = x[i - P];",
        "    if (N > NY) {",
        "        for (i = 0; i < M; ++i)",
        "            out[NY + i] = (u[i] - taylorid_u_offset[i]) / taylorid_u_scale[i];",
        "        for (i = NY + M; i < N; ++i) out[i] = x[i - M];",
        "    }",
        "}",
        "",
        "#endif /* TAYLORID_MODEL_H */",
    ]
    # the window's sizes as TAYLORID_NY, ... so that including the header defines no short names
    return re.sub(r"\b(NY|N|M|P)\b", r"TAYLORID_\1", "\n".join(lines))


def render_equations(
    system: Any, format: str = "text", precision: int = 4, *, tol: float = 0.0, shown: Any = None
) -> str:
    """The equations of ``system`` as ``format`` ``"text"``, ``"latex"`` or ``"python"``.

    ``shown(row, coef)`` may say which coefficients of equation ``row`` (states,
    then outputs) to write (default: the nonzero ones).
    """
    if format not in FORMATS:
        raise DataError(f"format must be one of {', '.join(FORMATS)}; got {format!r}.")
    if isinstance(precision, bool) or not isinstance(precision, int) or not 0 <= precision <= 17:
        raise DataError(
            f"precision must be a whole number of digits from 0 to 17, got {precision!r}."
        )
    if format == "text":
        return _text(system, precision, tol)
    if system.is_lagged:
        return _lagged(system, format, precision, shown)
    if format == "c":
        return _c(system, shown)
    return _latex(system, precision, shown) if format == "latex" else _python(system, shown)
