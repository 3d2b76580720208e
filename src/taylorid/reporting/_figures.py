"""The figures of an input-output report: records that read at 10^5 samples, spectra, Bode, poles.

Every function takes arrays and returns a Matplotlib figure; none writes a file. The
frequency-domain ones share `frequency_response`, the model's linearisation evaluated
on the unit circle (discrete time) or the imaginary axis (continuous time), and
`empirical_response`, the H1 estimate ``S_yu / S_uu`` from Welch averages of the data,
so that the two can be drawn on one axis.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.signal as sig

__all__ = [
    "ZOOM",
    "comparison_figure",
    "empirical_response",
    "frequency_response",
    "pole_zero_figure",
    "record_figure",
    "response_figure",
    "spectrum_figure",
    "transmission_zeros",
]

#: Samples of the zoomed window of a record plot; beyond it the whole record is an envelope.
ZOOM = 600

#: Bins of the envelope (min and max per bin) of the whole record.
ENVELOPE_BINS = 800


def _finite(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    return np.where(np.isfinite(a) & (np.abs(a) < 1e100), a, np.nan)


def envelope(k: np.ndarray, a: np.ndarray, bins: int = ENVELOPE_BINS) -> tuple[np.ndarray, ...]:
    """Bin centres and the min and max of ``a`` in each of ``bins`` bins (NaN ignored).

    A line of 10^5 points draws as a solid block; the band of its extremes per bin
    keeps every excursion and reads at any length.
    """
    n = len(a)
    edges = np.linspace(0, n, min(bins, n) + 1).astype(int)
    lo = np.empty(len(edges) - 1)
    hi = np.empty(len(edges) - 1)
    a = _finite(a)
    for i, (s, e) in enumerate(itertools.pairwise(edges)):
        piece = a[s:e]
        ok = piece[np.isfinite(piece)]
        lo[i], hi[i] = (ok.min(), ok.max()) if ok.size else (np.nan, np.nan)
    centres = k[np.clip((edges[:-1] + edges[1:]) // 2, 0, n - 1)]
    return centres, lo, hi


def _draw(ax: Any, k: np.ndarray, a: np.ndarray, style: dict[str, Any]) -> None:
    """``a`` against ``k``: the line itself up to `ENVELOPE_BINS` * 4 points, its envelope above."""
    if len(a) <= 4 * ENVELOPE_BINS:
        ax.plot(k, _finite(a), **style)
        return
    c, lo, hi = envelope(k, a)
    color = style.get("color", "k")
    ax.fill_between(
        c, lo, hi, color=color, alpha=style.get("alpha", 0.35), lw=0, label=style.get("label")
    )


def record_figure(
    k: np.ndarray,
    measured: np.ndarray,
    simulated: Sequence[tuple[str, np.ndarray]],
    names: Sequence[str],
    start: int,
    xlabel: str,
) -> Any:
    """Per output: the whole record (left; an envelope when long), a zoomed window (middle),
    and the error of each simulation over the whole record (right).

    ``simulated`` is a list of ``(label, outputs)``: one model, or several compared.
    The zoom shows `ZOOM` samples after the init window ``start``, where the
    curves can be told apart at any record length.
    """
    from ..utils._optional import pyplot

    plt = pyplot()
    p = measured.shape[1]
    fig, axes = plt.subplots(p, 3, figsize=(12, 2.1 * p + 0.8), squeeze=False)
    zoom = slice(start, min(len(k), start + ZOOM))
    colors = ["tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown"]
    for j in range(p):
        whole, near, err = axes[j]
        _draw(whole, k, measured[:, j], {"color": "k", "lw": 0.8, "label": "measured"})
        near.plot(k[zoom], measured[zoom, j], "k", lw=1.0, label="measured")
        for i, (label, ys) in enumerate(simulated):
            c = colors[i % len(colors)]
            _draw(whole, k, ys[:, j], {"color": c, "lw": 0.8, "alpha": 0.3, "label": label})
            near.plot(k[zoom], _finite(ys[zoom, j]), "--", color=c, lw=1.0, label=label)
            with np.errstate(over="ignore", invalid="ignore"):
                e = measured[start:, j] - ys[start : len(measured), j]
            _draw(err, k[start:], e, {"color": c, "lw": 0.7, "alpha": 0.5, "label": label})
        if start:
            whole.axvline(k[start], color="0.6", lw=0.6)
        err.axhline(0.0, color="0.6", lw=0.6)
        whole.set_ylabel(names[j])
        err.set_ylabel(f"error of {names[j]}")
        err.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    axes[0, 0].set_title(
        "whole record" + (" (min-max envelope)" if len(k) > 4 * ENVELOPE_BINS else ""), fontsize=9
    )
    axes[0, 1].set_title(f"samples {zoom.start} to {zoom.stop - 1}", fontsize=9)
    axes[0, 2].set_title("measured - simulated", fontsize=9)
    axes[0, 1].legend(loc="upper right", fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel(xlabel)
    fig.tight_layout()
    return fig


def _welch(x: np.ndarray, fs: float, nperseg: int) -> tuple[np.ndarray, np.ndarray]:
    return sig.welch(x, fs=fs, nperseg=nperseg, axis=0, detrend="constant")


def segment(n: int) -> int:
    """Welch's segment length: 2^k near n / 8, between 64 and 8192 (about 16 averages)."""
    return int(min(8192, max(64, 2 ** int(np.floor(np.log2(max(n, 2) / 8))))))


def spectrum_figure(
    measured: np.ndarray, error: np.ndarray, names: Sequence[str], fs: float, unit: str
) -> Any:
    """Power spectral density of each measured output and of its simulation error (Welch).

    Where the error's spectrum meets the output's, the model explains nothing at
    that frequency; a flat error floor is noise, a peak is unmodelled dynamics.
    """
    from ..utils._optional import pyplot

    plt = pyplot()
    p = measured.shape[1]
    fig, axes = plt.subplots(1, p, figsize=(min(12, 5 * p), 3.2), squeeze=False)
    n = segment(len(measured))
    for j in range(p):
        ax = axes[0, j]
        f, Py = _welch(measured[:, j] - measured[:, j].mean(), fs, n)
        e = np.nan_to_num(_finite(error[:, j]), nan=0.0)
        _, Pe = _welch(e, fs, n)
        ax.semilogy(f[1:], Py[1:], "k", lw=1.0, label=f"measured {names[j]}")
        ax.semilogy(f[1:], np.maximum(Pe[1:], 1e-300), "tab:red", lw=1.0, label="error")
        ax.set_xlabel(f"frequency [{unit}]")
        ax.set_ylabel("power spectral density")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def frequency_response(lin: Any, freqs: np.ndarray, dt: float) -> np.ndarray:
    """``H[f, output, input]`` of the linearisation ``lin`` at frequencies ``freqs`` (1 / time).

    ``C (zI - A)^-1 B + D`` with ``z = exp(2 pi i f dt)`` in discrete time and
    ``z = 2 pi i f`` in continuous time, by one solve per frequency.
    """
    A, B, C, D = (np.asarray(a, dtype=complex) for a in lin)
    n = A.shape[0]
    out = np.empty((len(freqs), C.shape[0], B.shape[1]), dtype=complex)
    eye = np.eye(n)
    for i, f in enumerate(freqs):
        s = 2j * np.pi * f
        z = np.exp(s * dt) if lin.time == "discrete" else s
        try:
            out[i] = C @ np.linalg.solve(z * eye - A, B) + D
        except np.linalg.LinAlgError:  # a pole on the grid
            out[i] = np.nan
    return out


def empirical_response(
    u: np.ndarray, y: np.ndarray, fs: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frequencies, the H1 estimate ``S_yu / S_uu`` ``[f, output, input]`` and the coherence.

    Welch averages over segments of `segment` samples (Hann window). With several
    inputs each pair is estimated alone, which is exact only for uncorrelated inputs;
    the coherence says where an estimate can be trusted (near 1).
    """
    n = segment(len(u))
    m, p = u.shape[1], y.shape[1]
    f, _ = _welch(u[:, 0], fs, n)
    H = np.empty((len(f), p, m), dtype=complex)
    coh = np.empty((len(f), p, m))
    for i in range(m):
        ui = u[:, i] - u[:, i].mean()
        _, Puu = _welch(ui, fs, n)
        for j in range(p):
            yj = y[:, j] - y[:, j].mean()
            _, Pyu = sig.csd(ui, yj, fs=fs, nperseg=n, detrend="constant")
            H[:, j, i] = Pyu / np.maximum(Puu, 1e-300)  # csd(u, y) = E[conj(U) Y]
            _, coh[:, j, i] = sig.coherence(ui, yj, fs=fs, nperseg=n)
    return f, H, coh


def response_figure(
    f: np.ndarray,
    H_model: np.ndarray,
    H_data: np.ndarray,
    coherence: np.ndarray,
    in_names: Sequence[str],
    out_names: Sequence[str],
    unit: str,
) -> Any:
    """Bode magnitude and phase of the linearisation beside the data's H1 estimate, per pair."""
    from ..utils._optional import pyplot

    plt = pyplot()
    p, m = H_model.shape[1], H_model.shape[2]
    pairs = [(j, i) for j in range(p) for i in range(m)][:4]
    fig, axes = plt.subplots(
        2, len(pairs), figsize=(5 * len(pairs), 5), squeeze=False, sharex="col"
    )
    keep = slice(1, None)  # no zero frequency on a log axis
    for c, (j, i) in enumerate(pairs):
        mag, ph = axes[0, c], axes[1, c]
        trusted = coherence[keep, j, i] > 0.5
        hd = H_data[keep, j, i]
        mag.loglog(f[keep], np.abs(hd), ".", color="0.6", ms=2, label="data, H1 estimate")
        mag.loglog(
            f[keep][trusted],
            np.abs(hd[trusted]),
            ".",
            color="k",
            ms=3,
            label="data, coherence > 0.5",
        )
        mag.loglog(
            f[keep],
            np.abs(H_model[keep, j, i]),
            "tab:red",
            lw=1.2,
            label="model, linearised at rest",
        )
        ph.semilogx(
            f[keep][trusted], np.degrees(np.unwrap(np.angle(hd)))[trusted], ".", color="k", ms=3
        )
        ph.semilogx(
            f[keep], np.degrees(np.unwrap(np.angle(H_model[keep, j, i]))), "tab:red", lw=1.2
        )
        from matplotlib.ticker import NullFormatter

        for ax in (mag, ph):
            ax.xaxis.set_minor_formatter(NullFormatter())
        mag.set_title(f"{in_names[i]} -> {out_names[j]}", fontsize=9)
        mag.set_ylabel("magnitude")
        ph.set_ylabel("phase [deg]")
        ph.set_xlabel(f"frequency [{unit}]")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def transmission_zeros(lin: Any) -> np.ndarray:
    """Finite transmission zeros of a square ``(A, B, C, D)``: the Rosenbrock pencil's eigenvalues.

    ``[[A, B], [C, D]] v = z [[I, 0], [0, 0]] v``; the pencil's infinite
    eigenvalues are dropped. Empty for a non-square system.
    """
    A, B, C, D = (np.asarray(a, dtype=float) for a in lin)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if m != p or m == 0:
        return np.zeros(0, dtype=complex)
    M = np.block([[A, B], [C, D]])
    N = np.zeros_like(M)
    N[:n, :n] = np.eye(n)
    with np.errstate(all="ignore"):
        z = sla.eigvals(M, N)
    return z[np.isfinite(z) & (np.abs(z) < 1e12)]


def pole_zero_figure(poles: np.ndarray, zeros: np.ndarray, time: str) -> Any:
    """Poles (x) and zeros (o) of the linearisation, with the unit circle in discrete time."""
    from ..utils._optional import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4.6, 4.2))
    if time == "discrete":
        th = np.linspace(0, 2 * np.pi, 400)
        ax.plot(np.cos(th), np.sin(th), color="0.6", lw=0.8)
    else:
        ax.axvline(0.0, color="0.6", lw=0.8)
    ax.axhline(0.0, color="0.85", lw=0.6)
    ax.plot(poles.real, poles.imag, "x", color="tab:red", ms=8, mew=1.6, label="poles")
    reach = max(1.2 if time == "discrete" else 0.0, 1.5 * float(np.abs(poles).max(initial=0.0)))
    reach = reach or 1.0
    near = zeros[np.abs(zeros) <= 3 * reach]
    if near.size:
        ax.plot(near.real, near.imag, "o", mfc="none", color="tab:blue", ms=7, label="zeros")
    if zeros.size > near.size:
        ax.set_title(f"{zeros.size - near.size} zero(s) beyond the view", fontsize=8)
    lim = max(reach, 1.1 * float(np.abs(near).max(initial=0.0)))
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_xlabel("real")
    ax.set_ylabel("imaginary")
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return fig


def comparison_figure(rows: Sequence[dict[str, Any]], names: Sequence[str]) -> Any:
    """Fit % of each model on each output, as grouped bars (the table's picture)."""
    from ..utils._optional import pyplot

    plt = pyplot()
    models = list(dict.fromkeys(r["model"] for r in rows))
    fig, ax = plt.subplots(figsize=(max(5, 1.4 * len(models) * len(names)), 3))
    width = 0.8 / max(len(names), 1)
    for j, name in enumerate(names):
        vals = [
            next(r["fit_percent"] for r in rows if r["model"] == mo and r["output"] == name)
            for mo in models
        ]
        ax.bar(np.arange(len(models)) + j * width, np.clip(vals, -100, 100), width, label=name)
    ax.set_xticks(np.arange(len(models)) + width * (len(names) - 1) / 2, models, fontsize=8)
    ax.set_ylabel("fit % (free run)")
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
