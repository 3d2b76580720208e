"""Peers measured side by side: SysIdentPy (FROLS polynomial NARX) and PySINDy (discrete time).

Both run on a benchmark's own protocol, with their configuration (lags, and
PySINDy's sparsity threshold) chosen on the held-out tail of the estimation
data, never on a test set, then refitted on all of it. Test records are
simulated in free run from their first ``max_lag`` measured samples (records
that start at rest, init window 0, start from zero lags). Both get the direct
term ``u[k]`` (the input is fed one sample ahead), as a polynomial NARX for
these records needs. Install them with ``pip install 'taylorid[bench]'``.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .datasets import Benchmark, Record, periodic_response

__all__ = ["PEERS", "PeerResult", "run_peer"]


@dataclass
class PeerResult:
    """A peer's test scores, its chosen configuration, and the held-out scores of every one."""

    name: str
    scores: dict[str, float]
    config: dict[str, Any]
    held_out: dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0


def _need(module: str) -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(
            f"the peer benchmark needs {module}: pip install 'taylorid[bench]'"
        ) from None


def _padded(rec: Record, lag: int, init_window: int) -> tuple[np.ndarray, np.ndarray, int]:
    """u, y with ``lag`` zero samples in front when the protocol starts at rest."""
    if init_window >= lag:
        return rec.u, rec.y, 0
    pad = lag
    u = np.vstack([np.zeros((pad, rec.u.shape[1])), rec.u])
    y = np.concatenate([np.zeros(pad), rec.y])
    return u, y, pad


# ------------------------------------------------------------------ SysIdentPy
def _ahead(u: np.ndarray) -> np.ndarray:
    """``u[k+1]`` at row k (last row repeated): lag 1 of it is ``u[k]``, the direct term."""
    return np.vstack([u[1:], u[-1:]])


def _sysidentpy_fit(u: np.ndarray, y: np.ndarray, lag: int, n_terms: int) -> Any:
    _need("sysidentpy")
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.model_structure_selection import FROLS
    from sysidentpy.parameter_estimation import LeastSquares

    model = FROLS(
        ylag=lag,
        xlag=lag,
        order_selection=True,
        info_criteria="aic",
        n_info_values=n_terms,
        estimator=LeastSquares(),
        basis_function=Polynomial(degree=3),
    )
    model.fit(X=_ahead(u), y=y[:, None])
    return model


def _sysidentpy_simulate(model: Any, u: np.ndarray, y: np.ndarray, lag: int) -> np.ndarray:
    with np.errstate(all="ignore"):
        out = model.predict(X=_ahead(u), y=y[:lag, None])
    return np.asarray(out, dtype=float).reshape(-1)[: len(y)]


# --------------------------------------------------------------------- PySINDy
def _windows(u: np.ndarray, y: np.ndarray, lag: int) -> tuple[np.ndarray, np.ndarray]:
    """States ``[y[k], ..., y[k-lag+1]]``, controls ``[u[k+1], ..., u[k-lag+2]]``.

    ``x[k+1] = f(x[k], u_ctrl[k])`` then has ``y[k+1]`` depend on ``u[k+1]``: the direct term.
    """
    K = len(y)
    ua = _ahead(u[:, None])[:, 0]
    X = np.column_stack([y[lag - 1 - i : K - i] for i in range(lag)])
    U = np.column_stack([ua[lag - 1 - i : K - i] for i in range(lag)])
    return X, U


def _pysindy_fit(u: np.ndarray, y: np.ndarray, lag: int, threshold: float) -> Any:
    ps = _need("pysindy")
    X, U = _windows(u[:, 0], y, lag)
    model = ps.DiscreteSINDy(
        optimizer=ps.STLSQ(threshold=threshold),
        feature_library=ps.PolynomialLibrary(degree=3),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(X, t=1, u=U)
    return model


def _pysindy_simulate(model: Any, u: np.ndarray, y: np.ndarray, lag: int) -> np.ndarray:
    """Free run of the fitted model: its coefficients on its library's monomials.

    The same map as ``model.simulate`` (``powers_`` reproduces its library's
    ``transform`` exactly), in a plain loop: ``simulate`` calls ``predict``
    once per step and took over 20 minutes on Silverbox's test sets.
    """
    X, U = _windows(u[:, 0], y, lag)
    powers = np.asarray(model.feature_library.powers_)
    coef = np.asarray(model.coefficients())
    out = np.full(len(y), np.nan)
    out[:lag] = y[:lag]
    x = X[0].copy()
    with np.errstate(all="ignore"):
        for k in range(len(X) - 1):
            z = np.concatenate([x, U[k]])
            x = coef @ np.prod(z[None, :] ** powers, axis=1)
            if not np.all(np.isfinite(x)) or np.abs(x).max() > 1e6 * (np.abs(y).max() + 1):
                break
            out[lag + k] = x[0]
    return out


@dataclass(frozen=True)
class _Peer:
    label: str
    fit: Callable[..., Any]
    simulate: Callable[..., np.ndarray]
    grid: Sequence[dict[str, Any]]


PEERS: dict[str, _Peer] = {
    "sysidentpy": _Peer(
        "SysIdentPy FROLS NARX (degree 3)",
        _sysidentpy_fit,
        _sysidentpy_simulate,
        [{"lag": lag, "n_terms": 40} for lag in (2, 4)],
    ),
    "pysindy": _Peer(
        "PySINDy discrete time (degree 3)",
        _pysindy_fit,
        _pysindy_simulate,
        [{"lag": lag, "threshold": 1e-3} for lag in (2, 4)],
    ),
}


def _rmse_after(y: np.ndarray, ysim: np.ndarray, start: int) -> float:
    e = y[start:] - ysim[start:]
    return float(np.sqrt(np.mean(e**2))) if np.all(np.isfinite(e)) else float("inf")


def run_peer(name: str, bench: Benchmark, validation_fraction: float = 0.2) -> PeerResult:
    """Choose the peer's configuration on held-out estimation data; score it on the tests.

    Examples
    --------
    >>> sorted(PEERS)
    ['pysindy', 'sysidentpy']
    """
    peer = PEERS[name]
    t0 = time.perf_counter()
    est = bench.train[0]
    cut = round(len(est.y) * (1 - validation_fraction))
    held: dict[str, float] = {}
    best, best_err = None, np.inf
    for cfg in peer.grid:
        lag = cfg["lag"]
        try:
            model = peer.fit(est.u[:cut], est.y[:cut], **cfg)
            ysim = peer.simulate(model, est.u[cut:], est.y[cut:], lag)
            err = _rmse_after(est.y[cut:], ysim, max(lag, bench.init_window))
        except (ValueError, np.linalg.LinAlgError):
            err = float("inf")
        held[str(cfg)] = err
        if err < best_err:
            best, best_err = cfg, err
    if best is None:
        return PeerResult(peer.label, dict.fromkeys(bench.tests, float("inf")), {}, held)
    us = np.vstack([r.u for r in bench.train])
    ys = np.concatenate([r.y for r in bench.train])
    model = peer.fit(us, ys, **best) if len(bench.train) > 1 else peer.fit(est.u, est.y, **best)
    scores = {}
    for tname, rec in bench.tests.items():
        if tname in bench.periodic:  # its periodic steady state, as taylorid's is scored

            def run(U: np.ndarray, rec: Record = rec) -> np.ndarray:
                reps = len(U) // len(rec.u)
                tiled = Record(U, np.tile(rec.y, reps), rec.ts, rec.name)
                u, y, pad = _padded(tiled, best["lag"], bench.init_window)
                return peer.simulate(model, u, y, best["lag"])[pad:]

            ysim = periodic_response(run, rec.u)[0]
        else:
            u, y, pad = _padded(rec, best["lag"], bench.init_window)
            ysim = peer.simulate(model, u, y, best["lag"])[pad:]
        scores[tname] = bench.score(rec.y, ysim)
    return PeerResult(peer.label, scores, best, held, time.perf_counter() - t0)
