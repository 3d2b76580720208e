"""The linear part of an output even in the states, read from its internal signal.

Where the output is an even function of a linear system's output, ``y = f(v)``,
``v = G u`` (a direction-blind speed sensor: ``f = |.|``), the record's best linear
approximation is near zero: a zero-mean input moves ``y`` the same way in both
directions. A linear model of ``u`` to ``y``, and the states a Kalman smoother gives
it, then carry nothing of ``v``, and Taylor terms started from them (in ``f`` or in
``g``) have nothing to grow from. Measured on the drive of the class test (three
states given, Taylor terms in ``g``): later data's NRMSE 0.97 to 1.05 on four seeds of
six, no better than the mean.

``y`` is however quadratic in ``v`` to second order, so it is a quadratic form in any
set of filtered inputs that spans ``G``'s impulse response. `internal_signal` takes a
Laguerre network of `LAGUERRE_ORDER` filters of each input (a few filters span a long
impulse response, where lags would need dozens), fits ``y`` by least squares on the
filters' outputs, their squares and products, for each pole of `LAGUERRE_POLES`, and
takes as ``v`` the direction of the best fit's quadratic form with its largest
eigenvalue (the form is ``f''`` times ``h h'`` for ``v = h' x``). The linear part
is then identified from ``u`` to ``v`` (the order search of the state form, on
``v``: `with_signal`), its output map refitted on ``y`` (`on_output`), and the fit goes on from
there as from any linear model: its smoothed states, the Taylor terms by least
squares on them, the refinement, with one difference: ``f`` is linear (`state_form`'s
``wiener``) and only ``g`` is a polynomial, the structure the start assumes. A
polynomial ``f`` also reached the held-out blocks, but its cubic of 4 states fitted
on 300 samples of the class test's drive diverged on later data. On the class test's
six seeds (500 samples) the whole fit's later data's NRMSE went to 0.09 to 0.60.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import scipy.signal as sig

from ..simulation._linear import LinearStateSpace

__all__ = [
    "LAGUERRE_ORDER",
    "LAGUERRE_POLES",
    "internal_signal",
    "laguerre_states",
    "on_output",
    "signal_order",
    "with_signal",
]

#: The Laguerre networks' poles tried, from a fast plant to a slow one ...
LAGUERRE_POLES = (0.3, 0.5, 0.7, 0.8, 0.9, 0.95)
#: ... and their filters per input: the quadratic form has (6 m)(6 m + 1) / 2 terms.
LAGUERRE_ORDER = 6
#: The most inputs the quadratic form is fitted for (78 products at two).
MAX_INPUTS = 2
#: ``v`` is a filtered input, exactly realisable at the network's order; a white noise of
#: this deviation (``v``'s is 1) keeps the subspace models' noise covariances, and their
#: Kalman filters' Riccati equations, regular.
NOISE_FLOOR = 0.01
#: The internal signal's order: the smallest whose linear model simulates this share of
#: ``v``'s held-out variance (``v`` is of the network's order, 6 an input, at most). On the
#: class test's drive 90 % took one or two states, from which the order ascent did not
#: always climb (one seed of six stayed at the mean's error); 99 % takes 4 to 6.
EXPLAINED = 0.99
#: The states' process noise, as a share of the output map's residual variance.
PROCESS_SHARE = 1e-3


def laguerre_states(u: np.ndarray, a: float, order: int = LAGUERRE_ORDER) -> np.ndarray:
    """The outputs (K, m * order) of a discrete Laguerre network of pole ``a`` on each
    column of ``u``, from rest: ``sqrt(1 - a^2) / (q - a)``, then all-pass sections
    ``(1 - a q) / (q - a)``.

    Examples
    --------
    >>> X = laguerre_states(np.r_[1.0, np.zeros(199)][:, None], 0.5, 3)
    >>> bool(np.allclose(X.T @ X, np.eye(3)))  # orthonormal impulse responses
    True
    """
    u = np.asarray(u, float).reshape(len(u), -1)
    out = []
    for j in range(u.shape[1]):
        x = sig.lfilter([0.0, np.sqrt(1.0 - a * a)], [1.0, -a], u[:, j])
        for _ in range(order):
            out.append(x)
            x = sig.lfilter([-a, 1.0], [1.0, -a], x)
    return np.column_stack(out)


def _quadratic(X: np.ndarray) -> np.ndarray:
    """``[1, X, X_i X_j (i <= j)]``, row by row."""
    i, j = np.triu_indices(X.shape[1])
    return np.column_stack([np.ones(len(X)), X, X[:, i] * X[:, j]])


def internal_signal(scaled: list, est: list) -> tuple[list[np.ndarray], dict[str, Any]] | None:
    """The internal signal ``v`` of every whole record of ``scaled`` (unit deviation on the
    estimation pieces ``est``), and what found it; None where it does not apply (one
    output, at most `MAX_INPUTS` inputs) or the quadratic form explains no more of ``y``
    than the filters' linear terms do (no even part to read ``v`` from)."""
    if scaled[0].y.shape[1] != 1 or scaled[0].u.shape[1] > MAX_INPUTS:
        return None
    best = None
    for a in LAGUERRE_POLES:
        X = [laguerre_states(rec.u, a) for rec in scaled]
        burn = int(np.ceil(3.0 / (1.0 - a)))  # the network's own transient from rest
        rows = [(X[e.source][e.span], e.y[:, 0]) for e in est]
        rows = [(x[burn:], y[burn:]) for x, y in rows if len(y) > 2 * burn]
        if not rows:
            continue
        Z = np.vstack([x for x, _ in rows])
        Y = np.concatenate([y for _, y in rows])
        Phi = _quadratic(Z)
        if len(Y) < 2 * Phi.shape[1]:
            continue
        theta, *_ = np.linalg.lstsq(Phi, Y, rcond=None)
        mse = float(np.mean((Phi @ theta - Y) ** 2))
        if best is None or mse < best[0]:
            best = (mse, a, theta, X, Z, Y)
    if best is None:
        return None
    mse, a, theta, X, Z, Y = best
    k = Z.shape[1]
    lin_fit = np.column_stack([np.ones(len(Z)), Z])  # the filters' linear terms alone
    lin_mse = float(np.mean((lin_fit @ np.linalg.lstsq(lin_fit, Y, rcond=None)[0] - Y) ** 2))
    if not mse < lin_mse:
        return None
    i, j = np.triu_indices(k)
    Q = np.zeros((k, k))
    Q[i, j] = theta[1 + k :]
    Q = (Q + Q.T) / 2.0
    w, V = np.linalg.eigh(Q)
    h = V[:, int(np.argmax(np.abs(w)))]
    scale = float(np.std(Z @ h))
    if not scale > 0:
        return None
    info = {
        "laguerre_pole": float(a),
        "explained": float(1.0 - mse / np.var(Y)),
        "linear_explained": float(1.0 - lin_mse / np.var(Y)),
    }
    rng = np.random.default_rng(0)  # the floor's noise: the same on every fit
    return [x @ (h / scale) + NOISE_FLOOR * rng.standard_normal(len(x)) for x in X], info


def with_signal(records: list, v: list[np.ndarray]) -> list:
    """``records`` (whole records or pieces of them) with ``v`` as their output."""
    return [dataclasses.replace(rec, y=v[rec.source][rec.span][:, None]) for rec in records]


def on_output(lin: LinearStateSpace, scaled: list, est: list) -> LinearStateSpace:
    """``lin`` (a model of ``u`` to ``v``) with its output map ``C``, ``D`` refitted on
    the records' ``y`` by least squares over the estimation pieces, its states run from
    rest on each whole record; ``R`` the residuals' covariance."""
    runs = [lin.simulate(rec.u)[0] for rec in scaled]
    Z = np.vstack([np.hstack([runs[e.source][e.span], e.u]) for e in est])
    Y = np.vstack([e.y for e in est])
    CD, *_ = np.linalg.lstsq(Z, Y, rcond=None)
    res = Y - Z @ CD
    n = lin.n_states
    R = np.atleast_2d(res.T @ res / max(len(Y) - Z.shape[1], 1))
    # v is a filtered input, without noise: a process noise well below the output's
    # keeps the smoother's states near the run from rest (and its Riccati equation solvable)
    Q = PROCESS_SHARE * float(np.trace(R)) / len(R) * np.eye(n)
    return LinearStateSpace(
        lin.A, lin.B, CD[:n].T, CD[n:].T, Q, R, np.zeros((n, Y.shape[1])), lin.singular_values
    )


def signal_order(errors: dict[int, float]) -> int:
    """The smallest order whose held-out MSE on ``v`` (unit deviation) is within
    ``1 - EXPLAINED``; the best where none is."""
    enough = [n for n, e in errors.items() if e <= 1.0 - EXPLAINED]
    return min(enough) if enough else min(errors, key=lambda n: errors[n])
