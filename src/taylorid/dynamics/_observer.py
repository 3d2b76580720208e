"""The model's own observer and k-step-ahead prediction.

`extended_kalman` filters a record through a state-space structure with the
exact Jacobians of its one-sample step (the RK4 step differentiated for
continuous time) and of its output; `predict_ahead` gives, for every sample
``t``, the output predicted ``horizon`` samples ahead from the measurements up
to ``t - horizon``: the filtered state at ``t - horizon`` run open loop. A
lagged structure needs no filter: its state is the window of measured values.
Horizon 1 is one-step-ahead prediction; a horizon longer than the record is
the free run.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..exceptions import DataError
from ..simulation._integrate import rk4_sensitivity_step
from ..simulation._windows import simulate_windows

__all__ = ["extended_kalman", "predict_ahead", "step_with_jacobian"]


def step_with_jacobian(
    structure: Any, theta: np.ndarray, x: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The state one sample later (n,) and its exact Jacobian with respect to ``x`` (n, n)."""
    xb, ub = x[None], u[None]
    if not structure.continuous:
        return structure.rate(xb, ub, theta)[0], structure.jacobians(xb, ub, theta)[0][0]

    def rate(xs: np.ndarray, us: np.ndarray, S: np.ndarray | None) -> tuple:
        v = structure.rate(xs, us, theta)
        return v, None if S is None else structure.jacobians(xs, us, theta)[0] @ S

    h = structure.dt / structure.substeps
    S = np.eye(structure.n)[None]
    for _ in range(structure.substeps):
        xb, S = rk4_sensitivity_step(rate, xb, S, h, ub, ub, ub)
    return xb[0], S[0]


def extended_kalman(
    structure: Any,
    theta: np.ndarray,
    U: np.ndarray,
    Y: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    x0: np.ndarray | None = None,
    P0: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Filtered states (K, n) after each measurement, and the prior of the first (n,).

    All in the model's coordinates (scaled ``U``, ``Y``). The covariance update is
    Joseph's form, which stays symmetric and positive semi-definite.
    """
    n = structure.n
    x = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).copy()
    P = np.eye(n) if P0 is None else np.asarray(P0, dtype=float).copy()
    prior0 = x.copy()
    out = np.empty((len(Y), n))
    eye = np.eye(n)
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(len(Y)):
            yk = structure.output(x[None], U[k][None], theta)[0]
            C = structure.jacobians(x[None], U[k][None], theta)[2][0]
            S = C @ P @ C.T + R
            try:
                gain = np.linalg.solve(S, C @ P).T  # P C' S^-1, S symmetric
            except np.linalg.LinAlgError:
                gain = np.zeros((n, len(yk)))
            x = x + gain @ (Y[k] - yk)
            IKC = eye - gain @ C
            P = IKC @ P @ IKC.T + gain @ R @ gain.T
            out[k] = x
            if k + 1 < len(Y):
                x, A = step_with_jacobian(structure, theta, x, U[k])
                P = A @ P @ A.T + Q
            if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
                raise DataError(
                    f"The observer diverged at sample {k}: the model cannot follow this record "
                    "(its free run leaves the data's range)."
                )
    return out, prior0


def predict_ahead(
    structure: Any,
    theta: np.ndarray,
    U: np.ndarray,
    Y: np.ndarray,
    horizon: int | tuple[int, ...],
    *,
    Q: np.ndarray | None = None,
    R: np.ndarray | None = None,
    x0: np.ndarray | None = None,
) -> Any:
    """Outputs (K, p) predicted ``horizon`` samples ahead, in the model's coordinates.

    ``yhat[t]`` uses the measurements ``Y[:t - horizon + 1]`` only; where there are
    none (``t < horizon``) it is the free run from the initial state. A tuple of
    horizons gives a dict of arrays from one pass of the observer.
    """
    horizons = horizon if isinstance(horizon, tuple) else (horizon,)
    filtered = None
    if not structure.run_start(1):  # latent states: the filter estimates them
        if Q is None or R is None:
            raise DataError("k-step prediction of a state-space model needs its noise covariances.")
        filtered = extended_kalman(structure, theta, U, Y, Q, R, x0)  # one pass for all
    out = {h: _ahead(structure, theta, U, Y, h, filtered) for h in horizons}
    return out if isinstance(horizon, tuple) else out[horizon]


def _ahead(
    structure: Any,
    theta: np.ndarray,
    U: np.ndarray,
    Y: np.ndarray,
    horizon: int,
    filtered: tuple[np.ndarray, np.ndarray] | None,
) -> np.ndarray:
    """One horizon's prediction, from the filter's output (state-space) or the lag windows."""
    K = len(Y)
    if structure.run_start(1):  # the state is the measured lag window at every sample
        windows = structure.lag_states(U, Y)  # window at s holds y[s-1], ...: exact states
        starts = np.arange(K) - horizon + 1  # the window holding y[t - horizon]
        yhat = simulate_windows(structure, theta, windows[0][None], U[None])[0][0]
        idx = np.flatnonzero(starts >= max(structure.na, structure.nu_lags, 1))  # full windows
        if idx.size:
            X0 = windows[starts[idx]]
            Uw = np.stack([U[s : s + horizon] for s in starts[idx]])
            yw = simulate_windows(structure, theta, X0, Uw)[0]
            yhat[idx] = yw[:, horizon - 1]
        return yhat
    filtered, prior = filtered
    yhat = simulate_windows(structure, theta, prior[None], U[None])[0][0]  # the free run
    t = np.arange(horizon, K)
    if t.size:
        X0 = filtered[t - horizon]
        Uw = np.stack([U[s - horizon : s + 1] for s in t])
        yw = simulate_windows(structure, theta, X0, Uw)[0]
        yhat[t] = yw[:, horizon]
    return yhat
