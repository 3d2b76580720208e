"""Self-contained HTML validation reports (figures embedded as PNG data URIs)."""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..files._safe import png_bytes
from ..simulation._record import SimulationResult
from ._validation import MeasuredStateModel, ResidualAnalysis, ValidationReport, residual_analysis
from ._verdict import diagnostic_rows

__all__ = [
    "HORIZONS",
    "compare_figure",
    "image_sections",
    "output_figure",
    "page_head",
    "png_text",
    "residual_figure",
    "validation_figure",
    "whiteness_section",
    "write_report",
]


def png_text(fig: Any) -> str:
    return base64.b64encode(png_bytes(fig)).decode("ascii")


def _plottable(a: np.ndarray) -> np.ndarray:
    """``a`` with values no axis can draw (non-finite, beyond 1e100) as NaN, which plots skip."""
    a = np.asarray(a, dtype=np.float64)
    return np.where(np.isfinite(a) & (np.abs(a) < 1e100), a, np.nan)


def _histogram(ax: Any, values: np.ndarray, bins: int = 60) -> None:
    """A histogram over the 0.5-99.5 % range of the finite values; outliers counted in the title.

    Outliers would otherwise set the range and put the bulk into one bar.
    """
    v = values[np.isfinite(values)]
    dropped = values.size - v.size
    if v.size:
        lo, hi = np.percentile(v / 2, [0.5, 99.5]) * 2  # halved: hi - lo cannot overflow
        if not np.isfinite(hi - lo) or abs(hi - lo) > 1e300:
            ax.set_title("residuals too large to draw", fontsize=7)
            return
        if not hi > lo:
            lo, hi = lo - 0.5, hi + 0.5
        inside = (v >= lo) & (v <= hi)
        dropped += int((~inside).sum())
        ax.hist(v[inside], bins=bins, range=(lo, hi), color="0.4")
    ax.locator_params(axis="x", nbins=5)
    if dropped:
        ax.set_title(f"{dropped} value(s) outside the range not shown", fontsize=7)


def validation_figure(
    model: MeasuredStateModel, t: np.ndarray, x: np.ndarray, sim: SimulationResult
) -> Any:
    """Measured against simulated states (left) and their difference (right), per state.

    At a small error the two curves of the left column are one line; the
    right column shows what separates them.
    """
    return compare_figure(t, x, sim.t, sim.x, model.state_names_, 0, "t")


def compare_figure(
    t: np.ndarray,
    measured: np.ndarray,
    t_sim: np.ndarray,
    simulated: np.ndarray,
    names: Sequence[str],
    start: int,
    xlabel: str,
) -> Any:
    """Measured against simulated signals (left) and their difference (right), per signal.

    Both reports draw it: states over time, or outputs over samples after an init
    window of ``start`` samples (a grey line marks its end; no error is drawn there).
    """
    from ..utils._optional import pyplot

    plt = pyplot()
    n = measured.shape[1]
    fig, axes = plt.subplots(n, 2, figsize=(10, 1.8 * n + 0.6), sharex=True, squeeze=False)
    k = len(t_sim)
    for i in range(n):
        ax = axes[i, 0]
        ax.plot(t, measured[:, i], "k", lw=1.0, label="measured")
        ax.plot(t_sim, _plottable(simulated[:, i]), "r--", lw=1.0, label="simulated (free run)")
        if start:
            ax.axvline(t[start], color="0.6", lw=0.6)
        ax.set_ylabel(names[i])
        with np.errstate(over="ignore", invalid="ignore"):
            err = measured[start:k, i] - simulated[start:k, i]
        axes[i, 1].plot(t_sim[start:k], _plottable(err), "b", lw=0.8)
        axes[i, 1].axhline(0.0, color="0.6", lw=0.6)
        axes[i, 1].set_ylabel(f"error of {names[i]}")
        axes[i, 1].ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[0, 1].set_title("measured - simulated", fontsize=9)
    axes[-1, 0].set_xlabel(xlabel)
    axes[-1, 1].set_xlabel(xlabel)
    fig.tight_layout()
    return fig


def residual_figure(
    model: Any,
    analysis: ResidualAnalysis,
    names: Sequence[str] | None = None,
    what: str = "one-step residual",
) -> Any:
    """Residual autocorrelation (left) and input-residual cross-correlation (right), 95 % bands."""
    from ..utils._optional import pyplot

    plt = pyplot()
    n = analysis.acf.shape[0]
    m = analysis.ccf.shape[0]
    fig, axes = plt.subplots(n, 2, figsize=(10, 1.8 * n + 0.8), squeeze=False)
    for i in range(n):
        ax = axes[i, 0]
        ax.axhspan(-analysis.band, analysis.band, color="#cde", lw=0)
        ax.vlines(analysis.lags, 0, analysis.acf[i], color="k", lw=1.2)
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_ylabel(f"e({(names or model.state_names_)[i]})")
        ax.set_ylim(-1.05, 1.05)
        cx = axes[i, 1]
        cx.axhspan(-analysis.band, analysis.band, color="#cde", lw=0)
        for j in range(m):
            name = model.input_names_[j] if j < len(model.input_names_) else f"u{j + 1}"
            cx.plot(analysis.cross_lags, analysis.ccf[j, i], lw=1.0, label=name)
        cx.axhline(0.0, color="0.5", lw=0.6)
        if m:
            cx.legend(loc="upper right", fontsize=7)
        else:
            cx.text(0.5, 0.5, "no inputs", ha="center", va="center", transform=cx.transAxes)
    axes[0, 0].set_title(f"autocorrelation of the {what}", fontsize=9)
    axes[0, 1].set_title("cross-correlation input -> residual", fontsize=9)
    axes[-1, 0].set_xlabel("lag [samples]")
    axes[-1, 1].set_xlabel("lag [samples] (u leads e for lag > 0)")
    fig.tight_layout()
    return fig


def write_report(
    path: Any,
    model: MeasuredStateModel,
    t: np.ndarray,
    x: np.ndarray,
    u: np.ndarray | None,
    report: ValidationReport,
    *,
    title: str = "taylorid validation report",
    inputs: Sequence[Any] = (),
) -> None:
    """One self-contained HTML page.

    Free run and error curves, the derivative fit and residual histograms, the
    residual analysis (autocorrelation, input cross-correlation, 95 % bands),
    the equations, the coefficients with 95 % intervals, and the diagnostics.
    """
    from ..files._safe import atomic_write_text
    from ..utils._optional import pyplot

    plt = pyplot()
    figs = []
    sim = report.simulation
    fig = validation_figure(model, t, x, sim)
    figs.append(("Measured and simulated states (free run)", png_text(fig)))
    plt.close(fig)
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged model is drawn, not raised
        measured, predicted, rows = model.one_step(x, u, t, return_rows=True)
        residual = measured - predicted
    if model.time == "continuous":
        n = x.shape[1]
        fig, axes = plt.subplots(n, 2, figsize=(10, 1.8 * n + 0.6), squeeze=False)
        for i in range(n):
            ax = axes[i, 0]
            ax.plot(t[rows], measured[:, i], "k", lw=0.8, label="estimated from data")
            ax.plot(t[rows], _plottable(predicted[:, i]), "r--", lw=0.8, label="model f(x, u)")
            ax.set_ylabel(f"{model.state_names_[i]}'")
            _histogram(axes[i, 1], _plottable(residual[:, i]))
            axes[i, 1].set_ylabel("count")
            axes[i, 1].set_xlabel(f"residual of {model.state_names_[i]}'")
        axes[0, 0].legend(loc="upper right", fontsize=8)
        fig.tight_layout()
        figs.append(("Derivative fit (one step) and residual histograms", png_text(fig)))
        plt.close(fig)
    U = None if u is None or not model.n_inputs_ else np.asarray(u).reshape(len(x), -1)
    analysis = residual_analysis(residual, None if U is None else U[rows])
    fig = residual_figure(model, analysis)
    figs.append(("Residual analysis (95 % bands of a white residual)", png_text(fig)))
    plt.close(fig)
    whiteness = whiteness_section(analysis, model.state_names_)
    rows = "".join(
        f"<tr><td>{html.escape(r['state'])}</td><td>{r['one_step_nrmse']:.4g}</td>"
        f"<td>{r['free_run_nrmse']:.4g}</td><td>{r['free_run_rmse']:.4g}</td>"
        f"<td>{r['free_run_fit_percent']:.2f}</td></tr>"
        for r in report.rows
    )
    coef_rows = "".join(
        f"<tr><td>{html.escape(c['equation'])}</td><td>{html.escape(c['term'])}</td>"
        f"<td>{c['coef']:.6g}</td><td>{c['stderr']:.3g}</td>"
        f"<td>[{c['ci95_low']:.6g}, {c['ci95_high']:.6g}]</td></tr>"
        for c in model.coefficient_table()
        if c["coef"] != 0
    )
    eqs = html.escape(model.equations(precision=4, min_contribution=1e-3))
    imgs = image_sections(figs)
    status = (
        ""
        if sim.success
        else f"<p class='warn'>Free run stopped early: {html.escape(sim.message)}</p>"
    )
    page = f"""{page_head(title)}
{status}
<h2>Validation</h2><table><tr><th>state</th><th>one-step NRMSE</th><th>free-run NRMSE</th>
<th>free-run RMSE</th><th>fit %</th></tr>{rows}</table>
{imgs}
{whiteness}
<h2>Equations (terms contributing at least 0.1 %)</h2><pre>{eqs}</pre>
<h2>Coefficients with 95 % confidence intervals</h2>
<table><tr><th>equation</th><th>term</th><th>coefficient</th><th>std. error</th>
<th>95 % CI</th></tr>
{coef_rows}</table>
{_diagnostics(model.diagnostics_)}
</body></html>
"""
    atomic_write_text(path, page, inputs=inputs)


def page_head(title: str) -> str:
    """The page's head, style and title, and the definitions of its figures."""
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:2em auto}}
table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:2px 6px;font-size:90%}}
.warn{{color:#a00}} .note{{color:#850}} .ok{{color:#060}} pre{{white-space:pre-wrap}}
ul.verdict li{{margin:0.3em 0}} img{{max-width:100%}}</style></head><body>
<h1>{html.escape(title)}</h1>
<p>NRMSE is the RMSE divided by the standard deviation of the measured signal;
fit % is MATLAB's <code>compare</code> fit, 100 (1 - |y - ŷ| / |y - mean(y)|).</p>"""


def image_sections(figs: list[tuple[str, str]]) -> str:
    return "".join(
        f"<h2>{html.escape(cap)}</h2>"
        f"<img alt='{html.escape(cap)}' src='data:image/png;base64,{b64}'>"
        for cap, b64 in figs
    )


def whiteness_section(analysis: ResidualAnalysis, names: Sequence[str]) -> str:
    """The residual-whiteness section: share of lags outside the 95 % band, per residual."""
    acf_out, ccf_out = analysis.outside()
    rows = "".join(
        f"<tr><td>{html.escape(name)}</td><td>{100 * acf_out[i]:.0f} %</td>"
        f"<td>{', '.join(f'{100 * ccf_out[j, i]:.0f} %' for j in range(ccf_out.shape[0])) or '-'}"
        f"</td></tr>"
        for i, name in enumerate(names)
    )
    K = analysis.lags[-1]
    return f"""<h2>Residual whiteness</h2>
<p>Share of lags outside the 95 % band (about 5 % for a white residual that
the input does not explain; lags 1 to {K} of the autocorrelation,
-{K} to {K} of the cross-correlation).</p>
<table><tr><th>residual</th><th>autocorrelation</th><th>cross-correlation with each input</th>
</tr>{rows}</table>"""


def _diagnostics(diag: dict[str, Any]) -> str:
    """The diagnostics as a table of dotted names and values (`diagnostic_rows`)."""
    rows = "".join(
        f"<tr><td>{html.escape(k)}</td><td>{html.escape(v)}</td></tr>"
        for k, v in diagnostic_rows(diag)
    )
    return f"<h2>Diagnostics</h2><table>{rows}</table>"


def output_figure(model: Any, u: Any, y: np.ndarray, w: int, sim: SimulationResult) -> Any:
    """Measured against simulated outputs (left) and the error after the init window (right)."""
    Y = np.asarray(y, dtype=float).reshape(len(y), -1)
    k = np.arange(len(Y), dtype=float)
    label = "sample (grey: end of the init window)" if w else "sample"
    return compare_figure(k, Y, k, sim.y, list(model.output_names_), w, label)


#: The horizons of the report's k-step curve, in samples (the free run is added).
HORIZONS = (1, 2, 5, 10, 20, 50, 100, 200)
