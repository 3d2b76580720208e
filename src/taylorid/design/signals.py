"""Excitation signals for identification experiments (seeded, amplitude-limited).

All functions take a time vector ``t`` (s) and return ``u`` of the same
length with ``max|u| <= amplitude``.

- `square`: the paper's Test 1 (a square wave / steps).
- `multisine` (Schroeder phases) and `chirp`: periodic signals with changes (Test 2).
- `band_limited_noise` and `prbs`: random excitation (Test 3).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["band_limited_noise", "chirp", "multisine", "prbs", "square"]


def _t(t: Any) -> np.ndarray:
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    if t.size < 2:
        raise ValueError("t needs at least two samples.")
    return t


def _limit(u: np.ndarray, amplitude: float) -> np.ndarray:
    if not amplitude > 0:
        raise ValueError(f"amplitude must be positive, got {amplitude!r}.")
    peak = float(np.max(np.abs(u)))
    return u * (amplitude / peak) if peak > 0 else u


def square(t: Any, period: float = 2.0, amplitude: float = 1.0, duty: float = 0.5) -> np.ndarray:
    """Square wave between ``+amplitude`` and ``-amplitude``.

    Examples
    --------
    >>> square(np.array([0.0, 0.4, 0.6, 0.9]), period=1.0).tolist()
    [1.0, 1.0, -1.0, -1.0]
    """
    t = _t(t)
    if not 0 < duty < 1:
        raise ValueError(f"duty must lie in (0, 1), got {duty}.")
    phase = np.mod(t - t[0], period) / period
    return np.where(phase < duty, amplitude, -amplitude).astype(float)


def multisine(
    t: Any,
    f_min: float = 0.1,
    f_max: float = 5.0,
    n_freqs: int = 20,
    amplitude: float = 1.0,
    phases: str = "schroeder",
    seed: Any = None,
) -> np.ndarray:
    """Sum of ``n_freqs`` equal-amplitude sines, log-spaced in ``[f_min, f_max]`` Hz.

    ``phases="schroeder"`` uses Schroeder's phases ``-pi k (k - 1) / n`` (low
    crest factor, deterministic); ``"random"`` draws them with ``seed``.
    """
    t = _t(t)
    f = np.geomspace(f_min, f_max, int(n_freqs))
    k = np.arange(1, len(f) + 1)
    if phases == "schroeder":
        phi = -np.pi * k * (k - 1) / len(f)
    elif phases == "random":
        phi = np.random.default_rng(seed).uniform(0, 2 * np.pi, len(f))
    else:
        raise ValueError(f"phases must be 'schroeder' or 'random', got {phases!r}.")
    u = np.sin(2 * np.pi * f[None, :] * (t[:, None] - t[0]) + phi[None, :]).sum(axis=1)
    return _limit(u, amplitude)


def chirp(t: Any, f0: float = 0.1, f1: float = 5.0, amplitude: float = 1.0) -> np.ndarray:
    """Linear frequency sweep from ``f0`` to ``f1`` Hz over the span of ``t``."""
    from scipy.signal import chirp as _chirp

    t = _t(t)
    tau = t - t[0]
    return amplitude * _chirp(tau, f0=f0, t1=tau[-1], f1=f1, method="linear")


def band_limited_noise(
    t: Any, bandwidth: float = 5.0, amplitude: float = 1.0, seed: Any = None
) -> np.ndarray:
    """Gaussian white noise low-pass filtered at ``bandwidth`` Hz (4th-order Butterworth,
    zero phase), scaled so that ``max|u| = amplitude``."""
    from scipy.signal import butter, sosfiltfilt

    t = _t(t)
    fs = 1.0 / float(np.median(np.diff(t)))
    if not 0 < bandwidth < fs / 2:
        raise ValueError(f"bandwidth must lie in (0, fs/2 = {fs / 2:g}) Hz, got {bandwidth}.")
    rng = np.random.default_rng(seed)
    sos = butter(4, bandwidth, fs=fs, output="sos")
    return _limit(sosfiltfilt(sos, rng.standard_normal(t.size)), amplitude)


def prbs(t: Any, hold: float = 0.2, amplitude: float = 1.0, seed: Any = None) -> np.ndarray:
    """Random binary signal ``±amplitude`` that may switch every ``hold`` seconds."""
    t = _t(t)
    rng = np.random.default_rng(seed)
    slot = np.floor((t - t[0]) / hold).astype(int)
    levels = rng.choice([-1.0, 1.0], size=int(slot.max()) + 1)
    return amplitude * levels[slot]
