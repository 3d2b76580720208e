"""Refinement of a fitted model by the free-run simulation error.

The linear-algebra fit minimises the equation error (derivatives), which is
the right start but not the end: what a user sees is the free-run
simulation. `refine_simulation_error` moves the coefficients of chosen
equations to minimise ``sum (y_sim - y)^2`` with `scipy.optimize.least_squares`
(trust region), warm-started from the linear solution. The simulation is
classical RK4 on the sample grid (`taylorid.simulation.simulate_batch`:
``substeps`` steps per sample, input linear between samples), run for all
parameter perturbations at once, so one pass
over the record gives the residuals and the forward-difference Jacobian.
A state that leaves ``bound`` is clipped there, so a diverging trial gives
large, finite residuals and the trust region shrinks instead of failing.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.optimize import least_squares

from ..dynamics.simulation import simulate_batch

if TYPE_CHECKING:
    from ._model import TaylorModel

__all__ = ["RefineResult", "batched_rk4", "refine_simulation_error"]


def batched_rk4(
    model: TaylorModel,
    coefs: np.ndarray,
    x0: np.ndarray,
    u: np.ndarray | None,
    dt: float,
    *,
    substeps: int = 1,
    bound: np.ndarray | None = None,
) -> np.ndarray:
    """Simulate ``B`` coefficient sets at once: ``coefs`` (B, n, L), ``x0`` (B, n) -> (K, B, n).

    The model's basis with each set of coefficients, through `simulate_batch`.
    """
    if u is None:
        raise ValueError("batched_rk4 needs the input samples (or an empty (K, 0) array).")
    B = x0.shape[0]
    basis = model.basis_

    def f(xb: np.ndarray, ub: np.ndarray) -> np.ndarray:
        z = np.hstack([xb, np.broadcast_to(ub, (B, ub.shape[-1]))])
        return np.einsum("bnl,bl->bn", coefs, basis.points(z))

    return simulate_batch(
        f, x0, u, dt, discrete=model.time == "discrete", substeps=substeps, bound=bound
    )


@dataclass
class RefineResult:
    """Outcome of a refinement: the new model and the optimiser's account."""

    model: TaylorModel
    cost_before: float
    cost_after: float
    nfev: int
    success: bool
    message: str


def refine_simulation_error(
    model: TaylorModel,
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
        Jacobian evaluations at most (each is one batched simulation).
    bound_factor : float
        States are clipped at this many times the training range.
    """
    n = model.n_states_
    rows = list(range(n)) if rows is None else list(rows)
    base = np.array(model.coef_, dtype=float)
    mask = np.zeros_like(base, dtype=bool)
    mask[rows] = base[rows] != 0
    theta0 = base[mask]
    P = theta0.size
    cvec = np.zeros(n)
    if np.ndim(output) == 0:
        cvec[int(output)] = 1.0
    else:
        cvec = np.asarray(output, dtype=float)
    bound = bound_factor * np.where(model.state_scale_ > 0, model.state_scale_, 1.0)
    step = 1e-6 * np.maximum(np.abs(theta0), 1e-3 * np.max(np.abs(theta0)))

    def simulate_all(theta: np.ndarray, with_jac: bool) -> tuple[np.ndarray, np.ndarray | None]:
        B = P + 1 if with_jac else 1
        coefs = np.repeat(base[None], B, axis=0)
        thetas = np.repeat(theta[None], B, axis=0)
        if with_jac:
            thetas[1:] += np.diag(step)
        coefs[:, mask] = thetas
        res, jac = [], []
        for x0, u, y, dt in records:
            uu = (
                np.zeros((len(y), 0))
                if u is None
                else np.asarray(u, dtype=float).reshape(len(y), -1)
            )
            X = batched_rk4(
                model,
                coefs,
                np.repeat(np.asarray(x0, float)[None], B, 0),
                uu,
                dt,
                substeps=substeps,
                bound=bound,
            )
            ysim = X[skip:] @ cvec  # (K', B)
            r = ysim[:, 0] - y[skip:]
            res.append(r)
            if with_jac:
                jac.append((ysim[:, 1:] - ysim[:, :1]) / step[None, :])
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
