"""Derivative estimators: from sampled states to ``x'``.

Each estimator is called as ``est(x, t)`` with ``x`` of shape (N, n) and a
strictly increasing ``t`` of length N, and returns ``(x_dot, valid)``:
``x_dot`` has the shape of ``x`` and ``valid`` is a boolean mask of the rows
it can serve. Rows it cannot serve (the ends of a centred stencil) are marked
invalid and trimmed by the model, never silently filled with a wrong value.

Estimators are registered by name (``get_differentiator("spline")``), so the
command line can list and choose them and one contract test covers them all.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ._params import ParamsMixin
from .exceptions import DataError

__all__ = [
    "Differentiator",
    "FiniteDifference",
    "SavitzkyGolay",
    "SmoothingSpline",
    "get_differentiator",
    "list_differentiators",
    "register",
]

_REGISTRY: dict[str, Callable[[], Differentiator]] = {}


def register(name: str) -> Callable[[type], type]:
    """Class decorator: make a differentiator available under ``name``."""

    def deco(cls: type) -> type:
        _REGISTRY[name] = cls
        cls.registry_name = name
        return cls

    return deco


def get_differentiator(name: str | Differentiator | None, **params: Any) -> Differentiator:
    """A differentiator by registry name, or the object itself.

    Examples
    --------
    >>> get_differentiator("fd", order=4)
    FiniteDifference(order=4)
    """
    if name is None:
        return FiniteDifference()
    if isinstance(name, Differentiator):
        return name
    try:
        return _REGISTRY[name](**params)
    except KeyError:
        raise ValueError(
            f"Unknown derivative estimator {name!r}; choose one of {list_differentiators()}."
        ) from None


def list_differentiators() -> list[str]:
    """Names of the registered derivative estimators."""
    return sorted(_REGISTRY)


def _uniform_step(t: np.ndarray, what: str) -> float:
    dt = np.diff(t)
    h = float(np.median(dt))
    if np.max(np.abs(dt - h)) > 1e-6 * h:
        raise DataError(
            f"{what} needs uniformly sampled t (steps vary from {dt.min():.6g} to {dt.max():.6g}); "
            f"use 'fd' or 'spline', which handle uneven sampling."
        )
    return h


class Differentiator(ParamsMixin):
    """Base class of derivative estimators."""

    registry_name = ""
    #: Minimum number of samples the estimator needs.
    min_samples = 3

    def __call__(self, x: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=np.float64)
        t = np.asarray(t, dtype=np.float64)
        squeeze = x.ndim == 1
        if squeeze:
            x = x[:, None]
        if x.shape[0] < self.min_samples:
            raise DataError(
                f"{type(self).__name__} needs at least {self.min_samples} samples, "
                f"got {x.shape[0]}."
            )
        dx, valid = self._differentiate(x, t)
        return (dx[:, 0] if squeeze else dx), valid

    def _differentiate(  # pragma: no cover
        self, x: np.ndarray, t: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError


@register("fd")
class FiniteDifference(Differentiator):
    """Central finite differences of order 2 or 4, on even or uneven sampling.

    Order 2 uses second-order one-sided differences at the two ends, so every
    row is valid. Order 4 uses the five-point Lagrange stencil (its weights
    computed per point, so uneven sampling is exact to fourth order) and marks
    the first and last two rows invalid.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 101)
    >>> dx, valid = FiniteDifference(order=4)(np.sin(t), t)
    >>> bool(np.max(np.abs(dx[valid] - np.cos(t[valid]))) < 1e-8), int((~valid).sum())
    (True, 4)
    """

    def __init__(self, order: int = 2) -> None:
        self.order = order

    def _differentiate(self, x: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = x.shape[0]
        if self.order == 2:
            return np.gradient(x, t, axis=0, edge_order=2), np.ones(n, dtype=bool)
        if self.order != 4:
            raise ValueError(f"FiniteDifference order must be 2 or 4, got {self.order!r}.")
        if n < 5:
            raise DataError(f"Fourth-order differences need at least 5 samples, got {n}.")
        dx = np.zeros_like(x)
        t0 = t[2:-2]
        pts = [t[k : n - 4 + k] for k in range(5)]
        for j in range(5):
            w = np.zeros_like(t0)
            for m in range(5):
                if m == j:
                    continue
                term = 1.0 / (pts[j] - pts[m])
                for k in range(5):
                    if k not in (j, m):
                        term = term * (t0 - pts[k]) / (pts[j] - pts[k])
                w += term
            dx[2:-2] += w[:, None] * x[j : n - 4 + j]
        valid = np.zeros(n, dtype=bool)
        valid[2:-2] = True
        return dx, valid


@register("savgol")
class SavitzkyGolay(Differentiator):
    """Savitzky-Golay smoothing differentiator (local polynomial least squares).

    Needs uniform sampling. The ends are served by a polynomial fitted to the
    first/last window (``mode="interp"``), so every row is valid.

    Parameters
    ----------
    window : int
        Odd window length in samples.
    polyorder : int
        Order of the local polynomial (< window).

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 201)
    >>> dx, _ = SavitzkyGolay(window=11, polyorder=3)(t**2, t)
    >>> bool(np.allclose(dx, 2 * t))
    True
    """

    def __init__(self, window: int = 11, polyorder: int = 3) -> None:
        self.window = window
        self.polyorder = polyorder

    def _differentiate(self, x: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from scipy.signal import savgol_filter

        h = _uniform_step(t, "Savitzky-Golay")
        w, p = int(self.window), int(self.polyorder)
        if w % 2 == 0 or w < 3:
            raise ValueError(f"SavitzkyGolay window must be odd and >= 3, got {w}.")
        if not 1 <= p < w:
            raise ValueError(
                f"SavitzkyGolay polyorder must satisfy 1 <= polyorder < window, got {p}."
            )
        if x.shape[0] < w:
            raise DataError(f"Savitzky-Golay window {w} is longer than the {x.shape[0]} samples.")
        dx = savgol_filter(x, w, p, deriv=1, delta=h, axis=0, mode="interp")
        return dx, np.ones(x.shape[0], dtype=bool)


@register("spline")
class SmoothingSpline(Differentiator):
    """Cubic smoothing spline per state, differentiated analytically.

    Uses `scipy.interpolate.make_smoothing_spline`; with ``lam=None`` the
    smoothing is chosen per state by generalised cross-validation (GCV), so it
    adapts to the noise in the data. Handles uneven sampling.

    Examples
    --------
    >>> t = np.linspace(0.0, 2 * np.pi, 400)
    >>> rng = np.random.default_rng(0)
    >>> dx, _ = SmoothingSpline()(np.sin(t) + 0.01 * rng.standard_normal(400), t)
    >>> bool(np.sqrt(np.mean((dx - np.cos(t))[20:-20] ** 2)) < 0.05)
    True
    """

    min_samples = 5

    def __init__(self, lam: float | None = None) -> None:
        self.lam = lam

    def _differentiate(self, x: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from scipy.interpolate import make_smoothing_spline

        dx = np.empty_like(x)
        self.lam_ = []
        for j in range(x.shape[1]):
            # Work in unit time and unit amplitude: GCV is then well scaled.
            scale = float(np.std(x[:, j])) or 1.0
            tau = (t - t[0]) / (t[-1] - t[0])
            spl = make_smoothing_spline(tau, x[:, j] / scale, lam=self.lam)
            dx[:, j] = spl.derivative()(tau) * scale / (t[-1] - t[0])
            self.lam_.append(getattr(spl, "lam", self.lam))
        return dx, np.ones(x.shape[0], dtype=bool)
