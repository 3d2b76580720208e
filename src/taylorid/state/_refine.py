"""Refinement of a fitted `TaylorModel` by the free-run simulation error, with exact gradients.

The linear-algebra fit minimises the equation error (derivatives), which is
the right start but not the end: what a user sees is the free-run
simulation. `refine_simulation_error` moves the coefficients of chosen
equations to minimise ``sum (y_sim - y)^2`` with `scipy.optimize.least_squares`
(trust region), warm-started from the linear solution. The model is the
``system_``'s state-space structure with the chosen coefficients free; the
simulation is classical RK4 on the sample grid (``substeps`` steps per sample,
the input linear between samples), or the map itself in discrete time, and it
carries the forward sensitivities ``S = dx/dtheta`` through every RK4 stage
(`taylorid.dynamics.rk4_sensitivity_step`), so one pass over a record gives
the residuals and the exact Jacobian: no finite differences. A state that
leaves ``bound`` is clipped there (its sensitivity zeroed), so a diverging trial
gives large, finite residuals and the trust region shrinks instead of failing.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from ..basis._library import MonomialLibrary
from ..simulation._integrate import clip_states, rk4_sensitivity_step, substep_inputs
from ..structures import StateSpaceStructure

__all__ = ["RefineResult", "refine_simulation_error", "simulate_sensitivities"]


@dataclass
class RefineResult:
    """Outcome of a refinement: the new model and the optimiser's account."""

    model: Any
    cost_before: float
    cost_after: float
    nfev: int
    success: bool
    message: str


def simulate_sensitivities(
    structure: StateSpaceStructure,
    theta: np.ndarray,
    x0: np.ndarray,
    u: np.ndarray,
    dt: float,
    *,
    substeps: int = 1,
    bound: np.ndarray | None = None,
    jacobian: bool = True,
) -> tuple[np.ndarray, np.ndarray | None]:
    """States (K, n) and, with ``jacobian``, their sensitivities (K, n, P) from ``x0``.

    ``u`` is (K, m), linear between samples for continuous structures (RK4 with
    ``substeps`` steps per sample); a discrete structure is iterated as it is.
    """
    F, _ = structure.split(theta)
    K, n, P = len(u), structure.n, structure.n_params
    lim = np.full(n, np.inf) if bound is None else np.asarray(bound, dtype=float)
    x = np.asarray(x0, dtype=float).reshape(1, n).copy()
    S = np.zeros((1, n, P)) if jacobian else None
    X = np.empty((K, n))
    dX = np.empty((K, n, P)) if jacobian else None
    h = dt / substeps

    def rate(xs: np.ndarray, us: np.ndarray, Ss: np.ndarray | None) -> tuple:
        return structure.rate_sensitivity(xs, us[None], F, Ss)

    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(K):
            X[k] = x[0]
            if dX is not None:
                dX[k] = S[0]
            if k == K - 1:
                break
            uk, uk1 = u[k], u[k + 1]
            if not structure.continuous:
                x, S = rate(x, uk, S)
            else:
                for s in range(substeps):
                    ua, um, ue = substep_inputs(uk, uk1, s, substeps)
                    x, S = rk4_sensitivity_step(rate, x, S, h, ua, um, ue)
            x, S = clip_states(x, S, lim)
    return X, dX


def refine_simulation_error(
    model: Any,
    records: Sequence[tuple[np.ndarray, np.ndarray | None, np.ndarray, float]],
    *,
    output: int | np.ndarray = 0,
    rows: Sequence[int] | None = None,
    skip: int = 0,
    substeps: int = 1,
    max_nfev: int = 30,
    bound_factor: float = 10.0,
) -> RefineResult:
    """Minimise the free-run simulation error of ``model`` over some records.

    Parameters
    ----------
    model : TaylorModel
        A fitted model (continuous or discrete); it is not modified.
    records : sequence of ``(x0, u, y, dt)``
        Initial state (n,), input (K, m) or None, measured output (K,), sample time.
    output : int or array (n,)
        The simulated output: a state index, or weights ``c`` with ``y = c . x``.
    rows : sequence of int, optional
        Equations whose coefficients are refined (default all); their
        nonzero coefficients are the parameters.
    skip : int
        Samples at the start of each record left out of the cost (transients).
    substeps : int
        RK4 steps per sample interval.
    max_nfev : int
        Residual evaluations at most (each gives the exact Jacobian too).
    bound_factor : float
        States are clipped at this many times the training range.

    Examples
    --------
    >>> import taylorid as ti
    >>> t = np.arange(0, 20, 0.05)
    >>> x = np.exp(-0.3 * t)[:, None]
    >>> m = ti.TaylorModel(degrees=(1,), differentiation="fd").fit(x + 0.002, t=t)
    >>> res = refine_simulation_error(m, [(x[0], None, x[:, 0], 0.05)])
    >>> bool(res.cost_after < res.cost_before), round(float(res.model.coef_[0, 0]), 3)
    (True, -0.3)
    """
    n = model.n_states_
    rows = list(range(n)) if rows is None else list(rows)
    base = np.array(model.coef_, dtype=float)
    mask = np.zeros_like(base, dtype=bool)
    mask[rows] = base[rows] != 0
    structure = _structure(model, mask)
    theta0 = base[mask]
    cvec = np.zeros(n)
    if np.ndim(output) == 0:
        cvec[int(output)] = 1.0
    else:
        cvec = np.asarray(output, dtype=float)
    bound = bound_factor * np.where(model.state_scale_ > 0, model.state_scale_, 1.0)
    m = model.n_inputs_

    def simulate_all(theta: np.ndarray, with_jac: bool) -> tuple[np.ndarray, np.ndarray | None]:
        full = structure.pack(_scatter(base, mask, theta, model.support_), structure.G0)
        res, jac = [], []
        for x0, u, y, dt in records:
            y = np.asarray(y, dtype=float).reshape(-1)
            uu = np.zeros((len(y), 0)) if u is None else np.asarray(u, float).reshape(len(y), m)
            X, dX = simulate_sensitivities(
                structure, full, x0, uu, dt, substeps=substeps, bound=bound, jacobian=with_jac
            )
            res.append(X[skip:] @ cvec - y[skip:])
            if with_jac:
                jac.append(np.einsum("i,kip->kp", cvec, dX[skip:]))
        return np.concatenate(res), (np.vstack(jac) if with_jac else None)

    cache: dict[str, Any] = {}

    def fun(theta: np.ndarray) -> np.ndarray:
        r, J = simulate_all(theta, True)
        cache["theta"], cache["J"] = theta.copy(), J
        return r

    def jac(theta: np.ndarray) -> np.ndarray:
        if "theta" in cache and np.array_equal(cache["theta"], theta):
            return cache["J"]
        return simulate_all(theta, True)[1]

    r0 = simulate_all(theta0, False)[0]
    cost0 = 0.5 * float(r0 @ r0)
    sol = least_squares(fun, theta0, jac=jac, method="trf", x_scale="jac", max_nfev=max_nfev)
    refined = copy.deepcopy(model)
    if sol.cost < cost0:
        refined.coef_ = base.copy()
        refined.coef_[mask] = sol.x
        refined.coef_stderr_ = None  # the least-squares errors no longer apply
        refined.diagnostics_ = dict(
            model.diagnostics_, refined="simulation error", refine_nfev=sol.nfev
        )
    return RefineResult(
        refined,
        cost0,
        min(float(sol.cost), cost0),
        int(sol.nfev),
        bool(sol.success),
        str(sol.message),
    )


def _structure(model: Any, mask: np.ndarray) -> StateSpaceStructure:
    """The model's state equation over its full library, the ``mask`` entries free."""
    lib, support = model.library_, model.support_
    n, m = model.n_states_, model.n_inputs_
    F = np.zeros((n, lib.n_output_features_))
    F[:, support] = model.coef_
    free = np.zeros(F.shape, dtype=bool)
    free[:, support] = mask
    lib_g = MonomialLibrary((1,)).build(n + m)
    G = np.zeros((n, n + m))
    G[:, :n] = np.eye(n)  # unused: the refined output is c . x
    none = np.zeros(G.shape, dtype=bool)
    return StateSpaceStructure(
        n, m, n, lib, lib_g, F, G, free, none, continuous=model.time == "continuous"
    )


def _scatter(
    base: np.ndarray, mask: np.ndarray, theta: np.ndarray, support: np.ndarray
) -> np.ndarray:
    """``F`` over the full library with the refined entries ``theta`` in place."""
    coef = base.copy()
    coef[mask] = theta
    F = np.zeros((base.shape[0], support.shape[0]))
    F[:, support] = coef
    return F
