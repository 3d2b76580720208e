"""The floor a fitted input-output model must beat: the mean and a least-squares ARX.

A model chosen among its own candidates is never worse on held-out data than its own
linear model, but that model can share its wrong order, and on a short record both
can be worse than a constant. So the fit also judges, by the same held-out free run
(`held_out_free_run`: the state from the record's first samples, one free run of the
whole record, scored on its held-out blocks), two models that need no choice of
states: the estimation data's mean, and a least-squares ARX

    y[k] = sum_i A_i y[k-i] + sum_j B_j u[k-j] + c,   i = 1..na, j = 0..nb-1

with its orders chosen on the held-out blocks from `ARX_ORDERS` (fitted on the
estimation pieces, as SysIdentPy's and MATLAB's ``arx`` fit it: one-step least
squares). A returned model that does not beat both gets a `FloorWarning` that says
so, with the figures (``diagnostics_["floor"]``).
"""

from __future__ import annotations

import itertools
import warnings
from typing import Any

import numpy as np
import scipy.signal as sig

from ..exceptions import FloorWarning
from ._plan import protocol_window
from ._select import EXACT
from ._settings import FitPlan
from ._stages import held_out_mse

__all__ = ["ARX_ORDERS", "arx_fit", "arx_free_run", "check_floor", "floor_models"]

#: The ARX orders tried (``na`` and ``nb`` each): SysIdentPy's and MATLAB's usual range.
ARX_ORDERS = (1, 2, 3, 4, 6, 8)


def _rows(U: np.ndarray, Y: np.ndarray, na: int, nb: int) -> tuple[np.ndarray, np.ndarray]:
    """The regressors ``[y[k-1..k-na], u[k..k-nb+1], 1]`` and targets ``y[k]`` of one piece."""
    d = max(na, nb - 1)
    K = len(Y)
    cols = [Y[d - i : K - i] for i in range(1, na + 1)]
    cols += [U[d - j : K - j] for j in range(nb)]
    cols.append(np.ones((K - d, 1)))
    return np.hstack(cols), Y[d:]


def arx_fit(pieces: list, na: int, nb: int) -> np.ndarray | None:
    """Least-squares ARX coefficients ``(p * na + m * nb + 1, p)`` over ``pieces``
    (records of scaled ``u``, ``y``), or ``None`` where they are too short for the orders."""
    d = max(na, nb - 1)
    use = [r for r in pieces if r.n_samples > d + 1]
    if not use:
        return None
    parts = [_rows(r.u, r.y, na, nb) for r in use]
    Phi = np.vstack([a for a, _ in parts])
    T = np.vstack([b for _, b in parts])
    if Phi.shape[0] <= Phi.shape[1]:
        return None
    theta = np.linalg.lstsq(Phi, T, rcond=None)[0]
    return theta if np.all(np.isfinite(theta)) else None


def arx_free_run(theta: np.ndarray, U: np.ndarray, Y: np.ndarray, na: int, nb: int, w: int):
    """The ARX's free run over a whole record, its first ``w`` samples the measured ones."""
    K, p = Y.shape
    m = U.shape[1]
    A = theta[: p * na].reshape(na, p, p)  # A[i - 1] maps y[k-i] (a row) to y[k]: y @ A
    B = theta[p * na : p * na + m * nb].reshape(nb, m, p)  # B[j] maps u[k-j] likewise
    c = theta[-1]
    ys = np.array(Y, dtype=float)
    if p == 1:
        a = np.concatenate([[1.0], -A[:, 0, 0]])
        gain = a.sum()
        if abs(gain) > 1e-9:  # about the equilibrium the constant sets, by a linear filter
            level = c[0] / gain
            past_y = (Y[w - na : w, 0] - level)[::-1]
            out = np.zeros(K - w)
            for i in range(m):
                b = B[:, i, 0]
                past_u = U[w - nb + 1 : w, i][::-1] if nb > 1 else np.zeros(0)
                zi = sig.lfiltic(b, a, past_y if i == 0 else np.zeros(na), past_u)
                out += sig.lfilter(b, a, U[w:, i], zi=zi)[0]
            ys[w:, 0] = out + level
            return ys
    for k in range(w, K):  # several outputs, or an integrator: step by step
        v = c.copy()
        for i in range(1, na + 1):
            v += ys[k - i] @ A[i - 1]
        for j in range(nb):
            v += U[k - j] @ B[j]
        ys[k] = v
        if not np.all(np.isfinite(v)) or np.max(np.abs(v)) > 1e12:
            ys[k:] = np.inf
            break
    return ys


def _held_mse(ys: np.ndarray, Y: np.ndarray, blocks: list) -> list[float]:
    with np.errstate(over="ignore", invalid="ignore"):
        return [float(np.mean((ys[b.span] - Y[b.span]) ** 2)) for b in blocks]


def floor_models(scaled: list, est: list, held: list) -> dict[str, Any]:
    """The mean's and the best ARX's held-out MSE (scaled outputs), by the held-out free run.

    ``scaled`` are the whole scaled records, ``est`` the estimation pieces, ``held`` the
    held-out blocks (`split_records`).
    """
    sources = sorted({b.source for b in held})
    mean = np.vstack([e.y for e in est]).mean(axis=0)
    errs = []
    for r in sources:
        Y = scaled[r].y
        errs += _held_mse(np.broadcast_to(mean, Y.shape), Y, [b for b in held if b.source == r])
    out: dict[str, Any] = {"mean": float(np.mean(errs))}
    p = scaled[0].y.shape[1]
    grid = list(itertools.product(ARX_ORDERS, ARX_ORDERS))
    if p > 1 or sum(s.n_samples for s in scaled) > 200_000:  # a step-by-step run: the diagonal
        grid = [(k, k) for k in ARX_ORDERS]
    best: tuple[float, tuple[int, int]] | None = None
    for na, nb in grid:
        theta = arx_fit(est, na, nb)
        if theta is None:
            continue
        errs = []
        for r in sources:
            U, Y = scaled[r].u, scaled[r].y
            w = max(protocol_window(len(Y)), na, nb)
            if w >= len(Y):
                errs = [np.inf]
                break
            ys = arx_free_run(theta, U, Y, na, nb, w)
            errs += _held_mse(ys, Y, [b for b in held if b.source == r])
        e = float(np.mean(errs)) if errs else np.inf
        if np.isfinite(e) and (best is None or e < best[0]):
            best = (e, (na, nb))
    if best is not None:
        out["arx"] = {"held_out_mse": best[0], "lags": list(best[1])}
    return out


def check_floor(
    plan: FitPlan, form: Any, theta: np.ndarray, scaled: list, est: list, held: list, diag: dict
) -> None:
    """Judge the returned model against the floor (`floor_models`), record it in
    ``diag["floor"]``, and warn (`FloorWarning`) when the model does not beat it all.

    Only where the plan judges by the held-out free run (the state and lagged forms);
    a refinement of a given system (``init_system=``) keeps its own judgement.
    """
    if plan.score is None or not held:
        return
    floor = floor_models(scaled, est, held)
    mine = float(held_out_mse(form, theta, plan))
    floor["model"] = mine
    beaten = {"the mean": floor["mean"]}
    if "arx" in floor:
        na, nb = floor["arx"]["lags"]
        beaten[f"a least-squares ARX (lags {na}, {nb})"] = floor["arx"]["held_out_mse"]
    # a model at a free run's rounding (`EXACT`) is exact: an ARX at 1e-31 does not beat it
    lost = {k: v for k, v in beaten.items() if not (mine < v or mine < EXACT)}
    floor["beaten"] = not lost
    diag["floor"] = floor
    if lost:
        others = " and ".join(f"{k} ({v:.4g})" for k, v in lost.items())
        warnings.warn(
            f"The returned model does not beat {others} on the held-out blocks of the "
            f"estimation data (its held-out MSE {mine:.4g}, outputs scaled to unit "
            f"deviation): it is the best of its own candidates, not a good model. Try "
            f"other orders (n_states) or lags (structure='lagged', lags=...), or more data.",
            FloorWarning,
            stacklevel=3,
        )
