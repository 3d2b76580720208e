"""How a lagged-form (NARX) `TaylorIOModel` fit starts: one-step least squares on the
measured lags, FROLS term selection, and where its branches start.

The state of the lagged form is its lag window, measured, so its windows need no
burn-in and no state estimate: the start is the paper's linear algebra on the
regressors, and the simulation-error stages refine it like the state form's.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..basis._library import MonomialLibrary
from ..exceptions import DataError
from ..simulation._record import Record
from ..simulation._windows import make_windows
from ..solvers._frols import frols
from ..structures import LaggedStructure
from ._plan import BOUND_FACTOR, LONG_FACTOR, held_out_free_run
from ._settings import FitPlan, Settings
from ._taylor import lstsq_scaled

__all__ = ["LAGGED_WINDOW", "init_lagged", "lagged_basis", "lagged_directions"]

#: The lagged form's short window: its state is measured, so it needs no burn-in, and
#: 256 samples is long enough for the simulation error to weigh the slow dynamics.
LAGGED_WINDOW = 256


def lagged_basis(
    n_vars: int, taylor_degrees: tuple[int, ...], bias: bool, terms: Any
) -> MonomialLibrary:
    """The basis of the lagged form over its ``n_vars`` regressors (fit and file reader)."""
    return MonomialLibrary((1, *taylor_degrees), bias, list(terms or ()) or None).build(n_vars)


def init_lagged(
    s: Settings, scaled: list, est: list, held: list, diag: dict[str, Any]
) -> tuple[dict[str, tuple[LaggedStructure, np.ndarray]], FitPlan]:
    """The lagged-form start: one-step least squares on measured lags, FROLS term selection.

    The linear terms always stay; FROLS with AIC picks the nonlinear ones per
    output. When the basis has terms beyond the linear part, the linear ARX model
    of the same lags (one-step least squares) is a second candidate, ``"linear"``.
    Short windows are 256 samples unless ``window`` is given, long ones 8 times
    that; no burn-in (the lag window is measured).
    """
    na, nb = (int(v) for v in s.lags)
    m, p = s.n_inputs, s.n_outputs
    feed = bool(s.feedthrough) and nb > 0
    nz = na * p + nb * m
    probe = LaggedStructure(na, nb, m, p, lagged_basis(nz, (), False, None), np.zeros((p, nz)),
                            np.ones((p, nz), bool), feedthrough=feed)  # fmt: skip
    k0 = max(na, nb - (0 if feed else 1), 1)
    Z, T, lag_states = [], [], []
    for e in est:
        U, Y, r = e.u, e.y, e.source
        if len(Y) <= k0 + 10:
            raise DataError(f"Record {r} is too short for lags {s.lags}: {len(Y)} samples to fit.")
        X = probe.lag_states(U, Y)  # depends on the lags only, not on the coefficients
        lag_states.append(X)
        Z.append(probe.regressors(X[k0:], U[k0:]))
        T.append(Y[k0:])
    Z, T = np.vstack(Z), np.vstack(T)
    candidates = {}
    degs, terms = s.taylor_degrees, s.extra_terms
    for name, d, t in ([("linear", (), ())] if degs or terms else []) + [("taylor", degs, terms)]:
        lib = lagged_basis(nz, d, s.include_bias, t)
        Phi = lib.transform(Z)
        free = np.ones((p, lib.n_output_features_), dtype=bool)
        if s.term_selection == "frols" and name == "taylor" and (degs or terms):
            free[:] = False
            keep = np.zeros(Phi.shape[1], dtype=bool)
            keep[lib.linear_columns_] = True  # the linear part always stays
            for j in range(p):
                sel, _ = frols(Phi, T[:, j], keep=keep)
                free[j, sel] = True
            diag["frols_terms"] = int(free.sum())
        Theta = np.zeros(free.shape)
        for j in range(p):
            cols = np.flatnonzero(free[j])
            Theta[j, cols] = lstsq_scaled(Phi[:, cols], T[:, j : j + 1])[0]
        form = LaggedStructure(na, nb, m, p, lib, Theta, free, feedthrough=feed)
        candidates[name] = (form, form.pack(Theta))
    span = min(e.n_samples for e in est) - k0
    hspan = min(h.n_samples for h in held) - k0

    def after_k0(piece: Record, X: np.ndarray) -> Record:  # the lags are all inside from k0
        sl = slice(piece.span.start + k0, piece.span.stop)
        return dataclasses.replace(piece, u=piece.u[k0:], y=piece.y[k0:], x=X[k0:], span=sl)

    recs = [after_k0(e, X) for e, X in zip(est, lag_states, strict=True)]
    hrecs = [after_k0(h, probe.lag_states(h.u, h.y)) for h in held]
    short = int(min(s.window or LAGGED_WINDOW, span))
    long_ = int(min(LONG_FACTOR * short, span))
    bound = BOUND_FACTOR * max(float(np.abs(r.y).max()) for r in recs)
    prep = FitPlan([(short, 0), (long_, 0)], recs, make_windows(hrecs, min(long_, hspan), 0), bound)
    prep.branch_directions = lagged_directions(na, nb, m, p, Z)
    # judged as the state form is, and as a user runs it: the lags of each record's first
    # samples, then one free run of the whole record, scored on its held-out blocks
    prep.score = lambda form, theta: held_out_free_run(form, theta, None, scaled, held, bound)
    diag["initialisation"] = {"chosen": "one-step least squares"}
    return candidates, prep


def lagged_directions(na: int, nb: int, m: int, p: int, Z: np.ndarray) -> np.ndarray:
    """Where the lagged form's branches start (nz, r), over its regressors ``Z``: along
    each output ``y[k-1]``, each output's difference ``y[k-1] - y[k-2]`` (a velocity:
    friction; with two output lags or more) and each input's newest sample (its
    saturation), each scaled to unit deviation on the estimation data."""
    eye = np.eye(Z.shape[1])
    V = [eye[j] for j in range(p)]
    V += [eye[j] - eye[p + j] for j in range(p if na >= 2 else 0)]
    V += [eye[na * p + i] for i in range(m if nb >= 1 else 0)]
    V = np.array(V).T
    sd = np.std(Z @ V, axis=0)
    return V / np.where(sd > 1e-12, sd, 1.0)
