"""`report`: one self-contained HTML page that says whether a fitted model can be trusted.

For an input-output model the page opens with a summary of the model and the data and
a verdict in words on each residual test and baseline (`taylorid.reporting._verdict`),
then shows what an engineer looks at: the record (readable at 10^5 samples: a zoomed
window and the whole record as an envelope), the error spectrum, the k-step curve,
the residual tests, the Bode plot of the linearisation at rest beside the data's own
frequency response, the poles and zeros, the candidates the fit weighed, the equations
with standard errors, and the diagnostics as tables. A measured-state model gets the
measured-state report (`taylorid.reporting._html.write_report`).
"""

from __future__ import annotations

import html
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..exceptions import DataError
from ..simulation._record import Record
from ..utils._validation import check_is_fitted
from . import metrics
from ._compare import LINEAR, compare
from ._figures import (
    empirical_response,
    frequency_response,
    pole_zero_figure,
    record_figure,
    response_figure,
    spectrum_figure,
    transmission_zeros,
)
from ._html import HORIZONS, image_sections, page_head, png_text, residual_figure, whiteness_section
from ._validation import ValidationReport, residual_analysis, validate_outputs
from ._verdict import diagnostic_rows, verdicts

__all__ = ["report", "write_io_report"]


def report(
    model: Any,
    data: Any,
    path: Any,
    *,
    init_window: int | None = None,
    title: str | None = None,
    others: Sequence[Any] = (),
    labels: Sequence[str] | None = None,
) -> ValidationReport:
    """Write the HTML report of a fitted model on a record; return its validation figures.

    Parameters
    ----------
    model : TaylorIOModel or TaylorModel
        A fitted model.
    data : Record, tuple, or Input_output_data
        Input-output models: ``(u, y)``, a `Record` or ``Input_output_data``.
        Measured-state models: ``(x, u, t)`` or a `Record` with ``x`` and ``t``.
    path : str or Path
        The page to write (``.html``); written whole or not at all.
    init_window : int, optional
        Samples the initial state comes from (input-output models).
    title : str, optional
    others : sequence of TaylorIOModel
        Models drawn and tabled beside ``model`` (MATLAB's ``compare``).
    labels : sequence of str, optional
        Their labels (default ``model 2``, ``model 3``, ...).

    Returns
    -------
    ValidationReport

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import taylorid as ti
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(800)
    >>> y = np.convolve(u, [0.0, 0.5, 0.25], mode="full")[:800] + 0.01 * rng.standard_normal(800)
    >>> m = ti.TaylorIOModel(n_states=2, degrees=(1,), max_iter=5).fit(u[:500], y[:500])
    >>> page = pathlib.Path(tempfile.mkdtemp()) / "report.html"
    >>> rep = ti.report(m, (u[500:], y[500:]), page)
    >>> "Verdict" in page.read_text()
    True
    """
    check_is_fitted(model)
    if str(path).lower().rsplit(".", 1)[-1] not in ("html", "htm"):
        raise DataError(f"{path}: the report is HTML; give a path ending in .html.")
    if model.system_.kind != "latent":
        return _state_report(model, data, path, title)
    rec = Record.from_data(*data) if isinstance(data, tuple) else Record.from_data(data)
    if rec.y is None:
        raise DataError("report: an input-output model's report needs measured outputs (u, y).")
    w = model.min_init_window if init_window is None else init_window
    return write_io_report(
        path, model, rec.u, rec.y, w, title=title or "taylorid report", others=others, labels=labels
    )


def _state_report(model: Any, data: Any, path: Any, title: str | None) -> ValidationReport:
    from ._html import write_report

    if isinstance(data, Record):
        x, u, t = data.x, data.u, data.t
    elif isinstance(data, tuple) and len(data) == 3:
        x, u, t = data
    else:
        raise DataError("report: a measured-state model's data is (x, u, t) or a Record.")
    rep = model.validate(x, u, t)
    write_report(
        path, model, np.asarray(t), np.asarray(x), u, rep, title=title or "taylorid report"
    )
    return rep


def _frequency_unit(system: Any) -> tuple[float, str]:
    """Sampling rate and the name of the frequency unit: per sample for a discrete system
    fitted without a sample time (its dt is 1), Hz otherwise (continuous time has one)."""
    if system.time == "discrete" and system.dt in (None, 1.0):
        return 1.0, "cycles per sample"
    return 1.0 / system.dt, "Hz"


def write_io_report(
    path: Any,
    model: Any,
    u: np.ndarray,
    y: np.ndarray,
    init_window: int,
    *,
    title: str = "taylorid report",
    inputs: Sequence[Any] = (),
    others: Sequence[Any] = (),
    labels: Sequence[str] | None = None,
) -> ValidationReport:
    """The report of an input-output model on ``(u, y)`` (see the module); returns its figures."""
    from ..files._safe import atomic_write_text

    U = np.asarray(u, dtype=float).reshape(len(y), -1)
    Y = np.asarray(y, dtype=float).reshape(len(y), -1)
    w = int(init_window)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a diverging run is drawn and said
        # one pass of the observer for every horizon the page shows
        rep = validate_outputs(model, U, Y, init_window=w, horizons=(1, *HORIZONS))
        page = _page(model, U, Y, w, rep, title, others, labels)
    atomic_write_text(path, page, inputs=inputs)
    return rep


def _page(model, U, Y, w, rep, title, others, labels) -> str:
    from ..utils._optional import pyplot

    plt = pyplot()
    system = model.system_
    names, in_names = list(model.output_names_), list(model.input_names_)
    sim = rep.simulation
    cmp = compare(
        (U, Y),
        model,
        *others,
        labels=["this model", *(labels or [f"model {i + 2}" for i in range(len(others))])],
        init_window=w,
        linear=True,
    )
    lin_y = cmp.outputs.get(LINEAR)
    lin_nrmse = None if lin_y is None else metrics.nrmse(Y[w:], lin_y[w:]).tolist()
    k = np.arange(len(Y), dtype=float)
    figs = []

    def add(caption: str, fig: Any) -> None:
        figs.append((caption, png_text(fig)))
        plt.close(fig)

    add(
        "Measured and simulated outputs: the whole record, a zoomed window, and the error",
        record_figure(
            k, Y, list(cmp.outputs.items()), names, w, "sample (grey: end of the init window)"
        ),
    )
    fs, unit = _frequency_unit(system)
    with np.errstate(all="ignore"):
        err = Y - sim.y[: len(Y)]
    add(
        "Spectrum of the outputs and of the simulation error (Welch)",
        spectrum_figure(Y[w:], err[w:], names, fs, unit),
    )
    add("k-step prediction error against the horizon", _k_step(Y, w, rep, names, plt))
    one = rep.predictions[1]
    analysis = residual_analysis((Y - one)[w:], U[w:] if U.shape[1] else None)
    add(
        "Residual tests (95 % bands of a white residual)",
        residual_figure(model, analysis, names, "one-step prediction residual"),
    )
    stable, gain, linear_html = (
        None,
        None,
        "<p>No linearisation at rest: the model has no inputs.</p>",
    )
    if U.shape[1]:
        try:
            lin = system.linearize()
        except DataError as exc:
            linear_html = f"<p class='warn'>No linearisation at rest: {html.escape(str(exc))}</p>"
        else:
            stable, gain, linear_html = _linear_part(
                lin, U[w:], Y[w:], fs, unit, in_names, names, add
            )
    acf_out, ccf_out = analysis.outside()
    said = verdicts(
        names,
        in_names if U.shape[1] else [],
        rep.rows,
        lin_nrmse,
        acf_out,
        ccf_out.reshape(-1, len(names)),
        int(analysis.lags[-1]),
        success=sim.success,
        floor=model.diagnostics_.get("floor"),
        stable=stable,
        gain_ratio=gain,
    )
    diag = getattr(model, "diagnostics_", {}) or {}
    return f"""{page_head(title)}
<h2>Summary</h2>{_summary(model, Y, w)}
<h2>Verdict</h2><ul class='verdict'>{
        "".join(f"<li class='{lv}'>{html.escape(s)}</li>" for lv, s in said)
    }</ul>
<h2>Validation (free run and k-step, after the init window)</h2>{_validation_table(rep)}
<h2>Comparison</h2>{_compare_table(cmp)}
{image_sections(figs[:4])}
{whiteness_section(analysis, names)}
<h2>Linearisation at rest</h2>{linear_html}
{image_sections(figs[4:])}
<h2>Candidates the fit weighed</h2>{_candidates(model, U, Y, w)}
<h2>Equations</h2><pre>{html.escape(model.equations())}</pre>
{_uncertainty(model)}
<h2>Diagnostics</h2>{_table(("item", "value"), diagnostic_rows(diag))}
</body></html>
"""


def _linear_part(lin, U, Y, fs, unit, in_names, names, add) -> tuple[bool, float, str]:
    """The Bode and pole-zero figures; stability, median gain ratio and the section's text."""
    poles = lin.poles()
    zeros = transmission_zeros(lin)
    f, H_data, coh = empirical_response(U, Y, fs)
    H_model = frequency_response(lin, f, 1.0 / fs)
    add(
        "Frequency response: the linearisation at rest against the data's estimate",
        response_figure(f, H_model, H_data, coh, in_names, names, unit),
    )
    add("Poles and zeros of the linearisation at rest", pole_zero_figure(poles, zeros, lin.time))
    stable = bool(np.all(np.abs(poles) < 1) if lin.time == "discrete" else np.all(poles.real < 0))
    ok = coh[1:] > 0.5
    with np.errstate(all="ignore"):
        ratio = np.abs(np.log(np.abs(H_model[1:]) / np.abs(H_data[1:])))[ok]
    gain = float(np.exp(np.median(ratio))) if ratio.size else float("nan")
    fmt = "; ".join
    text = (
        f"<p>{lin.time.capitalize()} time. <code>B</code> and <code>D</code> are per input "
        f"unit and <code>C</code>, <code>D</code> in output units; the state is the "
        f"model's scaled latent state.</p><p>Poles: {html.escape(fmt(_c(p) for p in poles))}"
        f"</p><p>Zeros: {html.escape(fmt(_c(z) for z in zeros) or 'none')}</p>"
    )
    return stable, gain, text


def _c(z: complex) -> str:
    return f"{z.real:.4g}" if abs(z.imag) < 1e-12 else f"{z.real:.4g} {z.imag:+.4g}j"


def _k_step(Y, w, rep, names, plt) -> Any:
    """The k-step NRMSE against the horizon, from the validation's own figures."""
    horizons = [h for h in HORIZONS if h < len(Y) - w]
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for j, name in enumerate(names):
        curve = [rep.rows[j]["k_step_nrmse"][h] for h in horizons]
        ax.plot(horizons, curve, "o-", lw=1.0, label=name)
        ax.axhline(rep.rows[j]["free_run_nrmse"], ls=":", color=ax.lines[-1].get_color())
    ax.set_xscale("log")
    ax.set_xlabel("prediction horizon [samples] (dotted: the free run)")
    ax.set_ylabel("NRMSE")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _table(heads: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in heads)
    head = f"<tr>{head}</tr>" if heads else ""
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows
    )
    return f"<table>{head}{body}</table>"


def _summary(model: Any, Y: np.ndarray, w: int) -> str:
    s = model.system_
    sel = model.diagnostics_.get("selection", {})
    form = sel.get("chosen", "given") if isinstance(sel, dict) else "given"
    dt = "1 (no sample time given)" if s.time == "discrete" and s.dt == 1.0 else f"{s.dt:g}"
    rows = [
        ("form", form),
        ("states", s.n_states),
        ("inputs", ", ".join(s.input_names)),
        ("outputs", ", ".join(s.output_names)),
        ("parameters", s.n_params),
        ("time", s.time),
        ("sample time", dt),
        ("fit time", f"{model.diagnostics_.get('fit_seconds', float('nan')):.3g} s"),
        ("record", f"{len(Y)} samples, init window {w}"),
    ]
    return _table((), rows)


def _validation_table(rep: ValidationReport) -> str:
    ks = [h for h in rep.rows[0]["k_step_nrmse"] if h in (1, 10, 100)]  # the curve has them all
    heads = ("output", "free-run RMSE", "free-run NRMSE", "fit %", *(f"{h}-step NRMSE" for h in ks))
    rows = [
        (
            r["output"],
            f"{r['free_run_rmse']:.4g}",
            f"{r['free_run_nrmse']:.4g}",
            f"{r['free_run_fit_percent']:.2f}",
            *(f"{r['k_step_nrmse'][h]:.4g}" for h in ks),
        )
        for r in rep.rows
    ]
    return _table(heads, rows)


def _compare_table(cmp: Any) -> str:
    rows = [
        (
            r["model"],
            r["output"],
            f"{r['rmse']:.4g}",
            f"{r['nrmse']:.4g}",
            f"{r['fit_percent']:.2f}",
        )
        for r in cmp.rows
    ]
    note = (
        f"<p>The free run of each model from the same init window; <i>{LINEAR}</i> is "
        "the linear model the fit started from (subspace identification).</p>"
    )
    return note + _table(("model", "output", "RMSE", "NRMSE", "fit %"), rows)


def _candidates(model: Any, U: np.ndarray, Y: np.ndarray, w: int) -> str:
    sel = model.diagnostics_.get("selection")
    if not isinstance(sel, dict) or "held_out_mse" not in sel:
        return "<p>The model was given, not selected: no candidates.</p>"
    cands = model.diagnostics_.get("candidates", {})
    kept = getattr(model, "candidates_", {}) or {}
    not_kept = sel.get("not_kept", {})
    rows = []
    for name, mse in sel["held_out_mse"].items():
        c = cands.get(name, {}) if isinstance(cands, dict) else {}
        test = "-"
        if name in kept:
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                wk = max(w, kept[name].min_init_window)
                ys = kept[name].simulate(U, y=Y, init_window=wk).y
            test = f"{float(np.mean(metrics.nrmse(Y[wk:], ys[wk:]))):.4g}"
        status = (
            "chosen" if name == sel.get("chosen") else not_kept.get(name, "higher held-out error")
        )
        rows.append(
            (
                name,
                c.get("n_parameters", "-"),
                f"{mse:.4g}",
                test,
                f"{c.get('seconds', float('nan')):.3g}",
                status,
            )
        )
    why = html.escape(str(sel.get("reason", "")))
    return (
        _table(
            (
                "candidate",
                "parameters",
                "held-out MSE (scaled)",
                "NRMSE on this record",
                "seconds",
                "outcome",
            ),
            rows,
        )
        + f"<p>Why: {why}.</p>"
    )


def _uncertainty(model: Any) -> str:
    table = getattr(model, "parameter_table", None)
    if table is None:
        return ""
    try:
        rows = table()
    except (DataError, ValueError, np.linalg.LinAlgError) as exc:
        return f"<p>No standard errors: {html.escape(str(exc))}</p>"
    shown = [(r["equation"], r["term"], f"{r['value']:.6g}", f"{r['stderr']:.3g}") for r in rows]
    return (
        "<h2>Parameters with standard errors</h2><p>From the Gauss-Newton matrix of the "
        "simulation error at the optimum (scaled coordinates).</p>"
        + _table(("equation", "term", "value", "std. error"), shown)
    )
