"""Derivative estimators: from sampled states to ``x'``.

Each estimator is called as ``est(x, t)`` with ``x`` of shape (N, n) and a
strictly increasing ``t`` of length N, and returns ``(x_dot, valid)``
(smoothing estimators also leave the smoothed states in ``x_smooth_``):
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

from ..exceptions import DataError
from ..utils._params import ParamsMixin
from ..utils._registry import Registry

__all__ = [
    "AutoDifferentiator",
    "Differentiator",
    "FiniteDifference",
    "KalmanSmoother",
    "SavitzkyGolay",
    "SmoothingSpline",
    "Whittaker",
    "get_differentiator",
    "list_differentiators",
    "register",
]


def _check_differentiator(name: str, cls: Any) -> None:
    if not (isinstance(cls, type) and issubclass(cls, Differentiator)):
        raise TypeError(f"register({name!r}) decorates a Differentiator subclass, got {cls!r}.")
    if not callable(getattr(cls, "_differentiate", None)):
        raise TypeError(f"{cls.__name__} lacks _differentiate(x, t) -> (dx, valid).")


_REGISTRY: Registry[type[Differentiator]] = Registry(
    "derivative estimator", check=_check_differentiator
)


def register(name: str, *, replace: bool = False) -> Callable[[type], type]:
    """Class decorator: make a differentiator available under ``name``.

    A built-in name (``fd``, ``spline``...) is replaced only with ``replace=True``.
    """

    def deco(cls: type) -> type:
        _REGISTRY.add(name, cls, replace=replace)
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
        return AutoDifferentiator()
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
        self.x_smooth_ = None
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
        self.x_smooth_ = savgol_filter(x, w, p, deriv=0, axis=0, mode="interp")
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
        smooth = np.empty_like(x)
        self.lam_ = []
        for j in range(x.shape[1]):
            # Work in units of the median sample step and of the signal's spread:
            # GCV's banded systems are then well scaled.
            scale = float(np.std(x[:, j])) or 1.0
            h = float(np.median(np.diff(t)))
            tau = (t - t[0]) / h
            spl = make_smoothing_spline(tau, x[:, j] / scale, lam=self.lam)
            dx[:, j] = spl.derivative()(tau) * scale / h
            smooth[:, j] = spl(tau) * scale
            self.lam_.append(getattr(spl, "lam", self.lam))
        self.x_smooth_ = smooth
        return dx, np.ones(x.shape[0], dtype=bool)


def _noise_sigma(y: np.ndarray, k: int = 3) -> np.ndarray:
    """Robust noise level per column from k-th differences (MAD, Gaussian consistent).

    For a signal sampled densely compared with its bandwidth, the k-th
    difference is dominated by the noise, whose variance it multiplies by
    ``C(2k, k)``.
    """
    import math

    d = np.diff(y, n=k, axis=0)
    mad = np.median(np.abs(d - np.median(d, axis=0)), axis=0)
    return 1.4826 * mad / math.sqrt(math.comb(2 * k, k))


def _whittaker_banded(n: int, order: int) -> np.ndarray:
    """Upper banded form of ``D^T D`` for the ``order``-th difference matrix D (n-order x n)."""
    from scipy import sparse

    coeffs = np.diff(np.eye(order + 1), n=order, axis=0)[0]  # e.g. [-1, 3, -3, 1]
    D = sparse.diags(
        [np.full(n - order, c) for c in coeffs],
        offsets=list(range(order + 1)),
        shape=(n - order, n),
    )
    DtD = (D.T @ D).todia()
    ab = np.zeros((order + 1, n))
    for off, data in zip(DtD.offsets, DtD.data, strict=True):
        if off >= 0:
            ab[order - off, off:] = data[off:]
    return ab


@register("whittaker")
class Whittaker(Differentiator):
    """Whittaker-Henderson smoother (penalised differences), then central differences.

    Minimises ``||y - z||^2 + lam ||D_d z||^2`` per state (Eilers 2003; with
    ``order=2`` this is the smoother of an integrated random walk, i.e. a
    discrete cubic smoothing spline and the RTS smoother of a constant-velocity
    Kalman model), solved as one banded system in O(N). With ``lam=None``
    the smoothing is chosen from the data: the noise level ``sigma`` is
    estimated robustly from third differences, then ``lam`` minimises Stein's
    unbiased risk estimate ``||y - z||^2 + 2 sigma^2 trace(H)`` (``rule="sure"``,
    with ``trace(H)`` from the smoother's frequency response), or makes the
    residual variance equal ``sigma^2`` (``rule="discrepancy"``, smoother).
    Needs uniform sampling.

    Examples
    --------
    >>> t = np.linspace(0.0, 10.0, 2001)
    >>> rng = np.random.default_rng(0)
    >>> x = np.sin(t) + 0.01 * rng.standard_normal(t.size)
    >>> dx, _ = Whittaker()(x, t)
    >>> bool(np.sqrt(np.mean((dx - np.cos(t))[50:-50] ** 2)) < 0.03)
    True
    """

    min_samples = 8

    def __init__(self, lam: float | None = None, order: int = 3, rule: str = "sure") -> None:
        self.lam = lam
        self.order = order
        self.rule = rule

    def _differentiate(self, x: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from scipy.linalg import solveh_banded

        h = _uniform_step(t, "The Whittaker smoother")
        n = x.shape[0]
        order = int(self.order)
        if order not in (2, 3, 4):
            raise ValueError(f"Whittaker order must be 2, 3 or 4, got {order}.")
        P = _whittaker_banded(n, order)
        sigma = _noise_sigma(x)

        def smooth(y: np.ndarray, lam: float) -> np.ndarray:
            ab = lam * P
            ab[-1] += 1.0
            return solveh_banded(ab, y, check_finite=False)

        # Away from the ends the smoother is a stationary filter with frequency
        # response 1 / (1 + lam (2 sin(w/2))^(2 order)); its diagonal, and so
        # trace(H) / N, is the mean of that response over the band.
        omega = np.linspace(0.0, np.pi, 4097)
        dpow = (2.0 * np.sin(omega / 2.0)) ** (2 * order)

        def trace_fraction(lam: float) -> float:
            resp = 1.0 / (1.0 + lam * dpow)
            return float(np.mean(0.5 * (resp[1:] + resp[:-1])))

        if self.rule not in ("sure", "discrepancy"):
            raise ValueError(f"Whittaker rule must be 'sure' or 'discrepancy', got {self.rule!r}.")

        z = np.empty_like(x)
        self.lam_ = []
        for j in range(x.shape[1]):
            y = x[:, j]
            lam = self.lam
            if lam is None:
                target = sigma[j] ** 2
                if not target > 1e-24 * max(float(np.var(y)), 1e-300):
                    lam = 0.0  # noise-free: no smoothing
                elif self.rule == "sure":
                    # Stein's unbiased risk: ||y - z||^2 + 2 sigma^2 trace(H), minimised
                    # over log10 lam on a grid, then refined by golden section.
                    def risk(e: float, y: np.ndarray = y, s2: float = target) -> float:
                        r = y - smooth(y, 10.0**e)
                        return float(r @ r) + 2.0 * s2 * n * trace_fraction(10.0**e)

                    grid = np.arange(-6.0, 10.01, 1.0)
                    vals = [risk(e) for e in grid]
                    i = int(np.argmin(vals))
                    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
                    g = (np.sqrt(5.0) - 1.0) / 2.0
                    c, d = b - g * (b - a), a + g * (b - a)
                    fc, fd = risk(c), risk(d)
                    for _ in range(25):
                        if fc < fd:
                            b, d, fd = d, c, fc
                            c = b - g * (b - a)
                            fc = risk(c)
                        else:
                            a, c, fc = c, d, fd
                            d = a + g * (b - a)
                            fd = risk(d)
                    lam = 10.0 ** (0.5 * (a + b))
                else:
                    # log10 lam: the residual variance grows with lam; above 1e10 the
                    # system I + lam D^T D is too ill-conditioned for Cholesky.
                    lo, hi = -8.0, 10.0
                    for _ in range(40):
                        mid = 0.5 * (lo + hi)
                        if np.mean((y - smooth(y, 10.0**mid)) ** 2) > target:
                            hi = mid
                        else:
                            lo = mid
                    lam = 10.0 ** (0.5 * (lo + hi))
            z[:, j] = smooth(y, float(lam)) if lam > 0 else y
            self.lam_.append(float(lam))
        self.noise_sigma_ = sigma
        self.x_smooth_ = z
        return np.gradient(z, h, axis=0, edge_order=2), np.ones(n, dtype=bool)


@register("kalman")
class KalmanSmoother(Differentiator):
    """Rauch-Tung-Striebel smoother of a constant-acceleration (white-jerk) model per state.

    State ``[p, v, a]``, measurement ``p`` with variance ``r``; process noise
    intensity ``q``. ``r`` defaults to the robust noise estimate of
    `Whittaker`; ``q`` (if ``None``) is chosen by maximising the innovations
    likelihood over a logarithmic grid, all grid values filtered at once.
    Handles uneven sampling. The derivative is the smoothed ``v``.

    Examples
    --------
    >>> t = np.linspace(0.0, 10.0, 1001)
    >>> rng = np.random.default_rng(1)
    >>> dx, _ = KalmanSmoother()(np.sin(t) + 0.01 * rng.standard_normal(t.size), t)
    >>> bool(np.sqrt(np.mean((dx - np.cos(t))[50:-50] ** 2)) < 0.05)
    True
    """

    min_samples = 8

    def __init__(self, q: float | None = None, r: float | None = None) -> None:
        self.q = q
        self.r = r

    def _differentiate(self, x: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n, m = x.shape
        h = np.diff(t)
        hm = float(np.median(h))
        r = _noise_sigma(x) ** 2 if self.r is None else np.full(m, float(self.r))
        r = np.maximum(r, 1e-20 * np.maximum(np.var(x, axis=0), 1e-300))
        if self.q is None:
            # scale of jerk: third differences over h^3; grid of 13 decades around it
            q0 = np.var(np.diff(x, n=3, axis=0), axis=0) / hm**5 + 1e-300
            grid = np.logspace(-6, 6, 13)
            qs = q0[:, None] * grid[None, :]  # (m, G)
            ll = self._filter(x, h, np.repeat(r[:, None], grid.size, 1), qs, loglik_only=True)
            q = qs[np.arange(m), np.argmax(ll, axis=1)]
        else:
            q = np.full(m, float(self.q))
        self.q_, self.r_ = q, r
        p, v = self._filter(x, h, r[:, None], q[:, None], loglik_only=False)
        self.x_smooth_ = p
        return v, np.ones(n, dtype=bool)

    @staticmethod
    def _filter(
        x: np.ndarray, h: np.ndarray, r: np.ndarray, q: np.ndarray, *, loglik_only: bool
    ) -> Any:
        n, m = x.shape
        B = r.shape[1]
        y = np.repeat(x[:, :, None], B, axis=2)  # (n, m, B)
        s = np.zeros((m, B, 3))
        s[..., 0] = y[0]
        P = np.zeros((m, B, 3, 3))
        hm = np.median(h)
        # diffuse but finite prior on rate and acceleration, from the data's own differences
        P[..., 0, 0] = r
        P[..., 1, 1] = (100 * np.var(np.diff(x, axis=0), axis=0) / hm**2 + 1e-300)[:, None]
        P[..., 2, 2] = (100 * np.var(np.diff(x, n=2, axis=0), axis=0) / hm**4 + 1e-300)[:, None]
        ll = np.zeros((m, B))
        keep_s, keep_P, keep_Pp, keep_F = [], [], [], []
        if not loglik_only:
            keep_s.append(s.copy())
            keep_P.append(P.copy())
        for k in range(1, n):
            dt = h[k - 1]
            F = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
            Qb = np.array(
                [
                    [dt**5 / 20, dt**4 / 8, dt**3 / 6],
                    [dt**4 / 8, dt**3 / 3, dt**2 / 2],
                    [dt**3 / 6, dt**2 / 2, dt],
                ]
            )
            sp = s @ F.T
            Pp = F @ P @ F.T + q[..., None, None] * Qb
            S = np.maximum(Pp[..., 0, 0] + r, 1e-300)
            innov = y[k] - sp[..., 0]
            K = Pp[..., :, 0] / S[..., None]
            s = sp + K * innov[..., None]
            P = Pp - K[..., :, None] * Pp[..., 0, None, :]
            ll -= 0.5 * (np.log(S) + innov**2 / S)
            if not loglik_only:
                keep_s.append(s.copy())
                keep_P.append(P.copy())
                keep_Pp.append(Pp)
                keep_F.append(F)
        if loglik_only:
            return ll
        v = np.empty((n, m))
        pos = np.empty((n, m))
        ss = keep_s[-1]
        v[-1] = ss[..., 0, 1]
        pos[-1] = ss[..., 0, 0]
        for k in range(n - 2, -1, -1):
            F, Pp, Pk = keep_F[k], keep_Pp[k], keep_P[k]
            C = Pk @ F.T @ np.linalg.inv(Pp)
            ss = keep_s[k] + (C @ (ss - keep_s[k] @ F.T)[..., None])[..., 0]
            v[k] = ss[..., 0, 1]
            pos[k] = ss[..., 0, 0]
        return pos, v


@register("auto")
class AutoDifferentiator(Differentiator):
    """The default: chooses an estimator and its smoothing from the data.

    Uniformly sampled data use `Whittaker` with the smoothing chosen by the
    discrepancy principle from the estimated noise level (no smoothing when
    the data are noise-free); unevenly sampled data use `SmoothingSpline`
    with GCV.
    """

    min_samples = 8

    def _differentiate(self, x: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dt = np.diff(t)
        uniform = np.max(np.abs(dt - np.median(dt))) <= 1e-6 * np.median(dt)
        self.chosen_ = Whittaker() if uniform else SmoothingSpline()
        out = self.chosen_(x, t)
        self.x_smooth_ = self.chosen_.x_smooth_
        return out


_REGISTRY.seal()  # the estimators above are the package's own
