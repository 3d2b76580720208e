"""The Taylor start of the state form: bases, the linear part, and the paper's least squares.

The Taylor terms are fitted by least squares on the smoothed states (the paper's
linear-algebra step, on estimated states); `state_space_bases` builds ``f``'s and
``g``'s bases, `taylor_start` the candidate, `data_poor` says when ridge candidates join.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..basis._library import MonomialLibrary
from ..simulation._linear import (
    LinearStateSpace,
    d2c,
)
from ..simulation._windows import window_mse
from ..structures import StateSpaceStructure
from ._blocks import CASCADE, wiener_hammerstein_start
from ._settings import FitPlan, Settings
from ._stages import start_excerpt

__all__ = [
    "MAX_TAYLOR_PARAMETERS",
    "RIDGE_GRID",
    "SAMPLES_PER_PARAMETER",
    "branch_directions",
    "data_poor",
    "linear_coefficients",
    "lstsq_scaled",
    "state_form",
    "state_space_bases",
    "states_least_squares",
    "taylor_start",
    "term_scales",
]


#: Fewer scored samples (times outputs) than this per parameter make a fit data-poor: then
#: Tikhonov-regularised Taylor candidates, of these strengths (relative to the scaled
#: outputs' unit variance), are refined too and judged on held-out data with the rest.
SAMPLES_PER_PARAMETER = 20

RIDGE_GRID = (1e-3, 1e-2)

#: The most parameters a Taylor candidate may have: each iteration factors a matrix of
#: this size, and a cubic basis over 12 states already has 6,700.
MAX_TAYLOR_PARAMETERS = 2000


def taylor_start(
    s: Settings, lin: LinearStateSpace, degs: tuple[int, ...], est: list, states: list, prep: Any
) -> tuple[StateSpaceStructure, np.ndarray, dict[str, Any]]:
    """The structure of ``degs`` and its start: the linear model, least squares on the
    smoothed states (discrete time) or the Wiener-Hammerstein split of the linear model
    (`wiener_hammerstein_start`: one input and output, discrete time), whichever
    simulates the held-out windows best."""
    form, theta = state_form(s, lin, degs, s.extra_terms, wiener=s.internal_start)
    starts = {"linear": theta}
    info: dict[str, Any] = {}
    if s.time == "discrete":
        head = start_excerpt(est)
        starts["least squares on smoothed states"] = states_least_squares(s, form, head, states)
        blocks = (
            None if s.internal_start else wiener_hammerstein_start(form, theta, lin, head, degs)
        )
        if blocks is not None:  # (a cascade's start reads the linear model, near zero there)
            starts[CASCADE], info["wiener_hammerstein"] = blocks
    scores = {k: window_mse(form, th, prep.held, prep.bound) for k, th in starts.items()}
    start = min(scores, key=lambda k: scores[k])
    return form, starts[start], {"held_out_mse": scores, "chosen": start, **info}


def data_poor(form: StateSpaceStructure, plan: FitPlan) -> bool:
    """Fewer than `SAMPLES_PER_PARAMETER` scored samples (times outputs) per parameter."""
    scored = sum(rec.n_samples for rec in plan.records) * form.p
    return form.n_params * SAMPLES_PER_PARAMETER > scored


def branch_directions(lin: LinearStateSpace, records: list) -> np.ndarray:
    """Where branches start (n + m, r): along each output ``[C D]``, each output's change
    over a sample ``[C (A - I), C B]`` (a velocity: friction) and each input (its
    saturation), each scaled to unit deviation on the estimation data."""
    n, m = lin.n_states, lin.B.shape[1]
    rate = np.hstack([lin.C @ (lin.A - np.eye(n)), lin.C @ lin.B])
    V = np.vstack([np.hstack([lin.C, lin.D]), rate, np.eye(m, n + m, n)]).T
    Z = np.vstack([np.hstack([rec.x, rec.u]) for rec in records])
    sd = np.std(Z @ V, axis=0)
    return V / np.where(sd > 1e-12, sd, 1.0)


def term_scales(form: StateSpaceStructure, records: list) -> np.ndarray:
    """Each parameter's term scale (its basis column's RMS on the estimation data); 0 for
    the linear part and the constant, which the regularisation leaves free."""
    Zf = np.vstack([np.hstack([rec.x, rec.u]) for rec in records])
    Zg = np.vstack([np.hstack([rec.x, rec.u]) if form.feedthrough else rec.x for rec in records])
    scales = []
    for lib, Z, cols in ((form.lib_f, Zf, form._cf), (form.lib_g, Zg, form._cg)):
        rms = np.sqrt(np.mean(lib.transform(Z) ** 2, axis=0))
        degree = np.r_[lib.powers_.sum(axis=1), np.full(len(lib.terms_), 2)]
        scales.append(np.where(degree > 1, rms, 0.0)[cols])
    return np.concatenate(scales)


def state_form(
    s: Settings, lin: LinearStateSpace, degs: tuple[int, ...], terms: Any, wiener: bool = False
) -> tuple[StateSpaceStructure, np.ndarray]:
    """The state-space structure of these degrees and terms, holding the linear model
    (``wiener``: ``f`` linear, the Taylor monomials in ``g`` alone)."""
    n, m, p = lin.n_states, s.n_inputs, s.n_outputs
    lib_f, lib_g = state_space_bases(
        n, m, degs, s.include_bias, terms, s.feedthrough, s.nonlinear_output, linear_f=wiener
    )
    F, G = linear_coefficients(s, lin, lib_f, lib_g)
    form = StateSpaceStructure(
        n,
        m,
        p,
        lib_f,
        lib_g,
        F,
        G,
        np.ones_like(F, dtype=bool),
        np.ones_like(G, dtype=bool),
        continuous=s.time == "continuous",
        dt=s.dt,
        substeps=int(s.substeps),
        feedthrough=bool(s.feedthrough),
    )
    return form, form.pack(F, G)


def state_space_bases(
    n: int,
    m: int,
    taylor_degrees: tuple[int, ...],
    bias: bool,
    terms: Any,
    feedthrough: bool,
    nonlinear_output: bool,
    linear_f: bool = False,
) -> tuple[MonomialLibrary, MonomialLibrary]:
    """The bases of ``f`` (over ``[x, u]``) and ``g`` (over ``[x, u]`` or ``x``).

    The one place they are built: the fit and the model-file reader both call it,
    so a file always gets the basis it was fitted with. ``linear_f``: ``f``'s basis is
    the linear part alone (a linear plant read through a static output map, where
    ``nonlinear_output`` gives ``g`` the degrees).
    """
    degs = (1, *taylor_degrees)
    lib_f = MonomialLibrary((1,) if linear_f else degs, bias, list(terms or ()) or None)
    lib_f = lib_f.build(n + m)
    lib_g = MonomialLibrary(degs if nonlinear_output else (1,), bias)
    return lib_f, lib_g.build(n + (m if feedthrough else 0))


def linear_coefficients(
    s: Settings, lin: LinearStateSpace, lib_f: MonomialLibrary, lib_g: MonomialLibrary
) -> tuple[np.ndarray, np.ndarray]:
    """``F``, ``G`` holding the linear model in the bases' degree-1 columns (zeros elsewhere).

    Continuous time takes the continuous ``(A, B)`` whose zero-order-hold
    discretisation is the subspace model's.
    """
    n, p = lin.n_states, s.n_outputs
    F = np.zeros((n, lib_f.n_output_features_))
    G = np.zeros((p, lib_g.n_output_features_))
    A, B = (lin.A, lin.B) if s.time == "discrete" else d2c(lin, s.dt)
    lin_f = lib_f.linear_columns_
    lin_g = lib_g.linear_columns_
    F[:, lin_f] = np.hstack([A, B])
    G[:, lin_g] = np.hstack([lin.C, lin.D])[:, : len(lin_g)]
    return F, G


def states_least_squares(
    s: Settings, form: StateSpaceStructure, est: list, states: list
) -> np.ndarray:
    """The paper's step on estimated states: regress x[k+1] and y[k] on the bases."""
    Zf, Xn, Zg, Yk = [], [], [], []
    for e in est:
        U, Y, X = e.u, e.y, states[e.source][e.span]
        Zf.append(np.hstack([X[:-1], U[:-1]]))
        Xn.append(X[1:])
        Zg.append(np.hstack([X, U]) if s.feedthrough else X)
        Yk.append(Y)
    F = lstsq_scaled(form.lib_f.transform(np.vstack(Zf)), np.vstack(Xn))
    G = lstsq_scaled(form.lib_g.transform(np.vstack(Zg)), np.vstack(Yk))
    return form.pack(F, G)


def lstsq_scaled(Phi: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Coefficients (targets, columns) by column-scaled least squares."""
    s = np.sqrt(np.mean(Phi**2, axis=0))
    s = np.where(s > 0, s, 1.0)
    coef = np.linalg.lstsq(Phi / s, T, rcond=None)[0]
    return (coef / s[:, None]).T
