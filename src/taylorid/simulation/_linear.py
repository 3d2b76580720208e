"""The linear state space: the model a latent-state fit starts from, and its tools.

`LinearStateSpace` (``x[k+1] = A x + B u``, ``y = C x + D u``, with noise
covariances), `stabilise` (eigenvalues reflected inside the unit circle),
`kalman_smoother` (steady-state Kalman filter and RTS smoother: the states a
Taylor fit starts on) and `d2c` (the continuous model a zero-order-hold
discretisation came from). Subspace identification, which finds one from data,
is `taylorid.latent.subspace`'s.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..exceptions import DataError
from ._kernels import lti_recursion

__all__ = [
    "LinearStateSpace",
    "StabilityWarning",
    "balance_states",
    "d2c",
    "kalman_smoother",
    "reflect_unstable",
    "stabilise",
]


class StabilityWarning(UserWarning):
    """An identified linear model was unstable and has been stabilised."""


@dataclass(frozen=True)
class LinearStateSpace:
    """``x[k+1] = A x[k] + B u[k] (+ w)``, ``y[k] = C x[k] + D u[k] (+ v)``.

    ``Q, R, S`` are the covariances of ``w``, ``v`` and their cross-covariance,
    estimated from the regression residuals; ``singular_values`` are the CVA
    canonical correlations the order was read from.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    S: np.ndarray
    singular_values: np.ndarray
    stabilised: bool = False

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def transformed(self, L: np.ndarray) -> LinearStateSpace:
        """The same model in coordinates ``x_new = L^-1 x`` (a similarity transform)."""
        Li = np.linalg.inv(L)
        return LinearStateSpace(
            Li @ self.A @ L,
            Li @ self.B,
            self.C @ L,
            self.D,
            Li @ self.Q @ Li.T,
            self.R,
            Li @ self.S,
            self.singular_values,
            self.stabilised,
        )

    def simulate(
        self, u: np.ndarray, x0: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Free-run states (K, n) and outputs (K, p) for inputs ``u`` (K, m).

        Examples
        --------
        >>> ss = LinearStateSpace(np.array([[0.5]]), np.array([[1.0]]), np.array([[2.0]]),
        ...     np.zeros((1, 1)), np.eye(1), np.eye(1), np.zeros((1, 1)), np.ones(1))
        >>> ss.simulate(np.ones((3, 1)))[1].ravel()
        array([0., 2., 3.])
        """
        u = np.asarray(u, dtype=float).reshape(len(u), -1)
        start = np.zeros(self.n_states) if x0 is None else x0
        x = lti_recursion(self.A, u @ self.B.T, start)
        return x, x @ self.C.T + u @ self.D.T


def reflect_unstable(A: np.ndarray, radius: float) -> np.ndarray:
    """``A`` with eigenvalues outside ``radius`` reflected (1/conj) and clamped inside it."""
    lam, V = np.linalg.eig(A)
    big = np.abs(lam) >= radius
    if not big.any():
        return A
    warnings.warn(
        f"The linear initial model is unstable (largest |eigenvalue| {np.abs(lam).max():.6g}); "
        f"{int(big.sum())} eigenvalue(s) reflected inside the unit circle.",
        StabilityWarning,
        stacklevel=3,
    )
    lam2 = np.where(big, lam / np.abs(lam) ** 2, lam)
    lam2 = np.where(np.abs(lam2) >= radius, lam2 / np.abs(lam2) * radius, lam2)
    return np.real(V @ np.diag(lam2) @ np.linalg.inv(V))


def stabilise(ss: LinearStateSpace, radius: float = 0.9999) -> LinearStateSpace:
    """Reflect eigenvalues of ``A`` outside ``radius`` inside it (``StabilityWarning``).

    Examples
    --------
    >>> ss = LinearStateSpace(np.array([[1.2]]), np.ones((1, 1)), np.ones((1, 1)),
    ...     np.zeros((1, 1)), np.eye(1), np.eye(1), np.zeros((1, 1)), np.ones(1))
    >>> import warnings; warnings.simplefilter("ignore")
    >>> float(stabilise(ss).A[0, 0])
    0.8333333333333334
    """
    A = reflect_unstable(ss.A, radius)
    if A is ss.A:
        return ss
    return LinearStateSpace(
        A, ss.B, ss.C, ss.D, ss.Q, ss.R, ss.S, ss.singular_values, stabilised=True
    )


def kalman_smoother(ss: LinearStateSpace, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Smoothed states (K, n) of ``ss`` given one record: steady-state Kalman filter + RTS.

    The noise covariances are the model's own ``Q`` and ``R`` (floored to keep
    the Riccati equation solvable).

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> ss = LinearStateSpace(np.array([[0.95]]), np.ones((1, 1)), np.ones((1, 1)),
    ...     np.zeros((1, 1)), 0.01 * np.eye(1), 0.01 * np.eye(1), np.zeros((1, 1)), np.ones(1))
    >>> u = rng.normal(size=(500, 1)); x, y = ss.simulate(u)
    >>> xs = kalman_smoother(ss, u, y + 0.1 * rng.normal(size=y.shape))
    >>> bool(np.sqrt(np.mean((xs - x) ** 2)) < 0.1)
    True
    """
    u = np.asarray(u, float).reshape(len(u), -1)
    y = np.asarray(y, float).reshape(len(y), -1)
    A, B, C, D = ss.A, ss.B, ss.C, ss.D
    n = A.shape[0]
    scale = max(float(np.trace(ss.R)) / max(ss.R.shape[0], 1), 1e-12)
    Q = (ss.Q + ss.Q.T) / 2 + 1e-6 * scale * np.eye(n)
    R = (ss.R + ss.R.T) / 2 + 1e-9 * scale * np.eye(ss.R.shape[0])
    P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)  # predicted covariance
    Kf = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)  # filter gain
    e = y - u @ D.T
    # filter: xf = xp + Kf (e - C xp), xp[k+1] = A xf[k] + B u[k]: one linear recursion
    L = np.eye(n) - Kf @ C
    xp = lti_recursion(A @ L, e @ (A @ Kf).T + u @ B.T, np.zeros(n))
    xf = xp @ L.T + e @ Kf.T
    Pf = P - Kf @ C @ P
    J = Pf @ A.T @ np.linalg.inv(P)
    # RTS, backward: xs[k] = J xs[k+1] + (xf[k] - J xp[k+1]), from xs[K-1] = xf[K-1]
    drive = xf[:-1] - xp[1:] @ J.T
    back = lti_recursion(J, np.vstack([drive[::-1], np.zeros((1, n))]), xf[-1])
    return back[::-1].copy()


def balance_states(
    ss: LinearStateSpace, states: list[np.ndarray]
) -> tuple[LinearStateSpace, list[np.ndarray], np.ndarray]:
    """The model and its state sequences in coordinates where the states are white.

    Subspace identification returns states in whatever basis its SVD gives, with
    scales that can differ by ten orders of magnitude (an integrator's state beside
    a fast mode's). In the new coordinates ``x_new = L^-1 x`` the smoothed states
    have zero correlation and unit variance, so that initial-state estimates, state
    bounds and the Taylor basis over the states are equally conditioned in every
    direction. Directions the data leave unexcited (variance below 1e-12 of the
    largest) are kept at the largest's scale instead of being blown up.
    """
    X = np.vstack(states)
    cov = np.cov(X, rowvar=False).reshape(X.shape[1], X.shape[1])
    w, V = np.linalg.eigh((cov + cov.T) / 2)
    w = np.maximum(w, 1e-12 * max(float(w.max()), 1e-300))
    L = V * np.sqrt(w)
    Li = (V / np.sqrt(w)).T
    return ss.transformed(L), [x @ Li.T for x in states], L


def d2c(ss: LinearStateSpace, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ``(Ac, Bc)`` whose zero-order-hold discretisation at ``dt`` is ``(A, B)``.

    Examples
    --------
    >>> ss = LinearStateSpace(np.array([[np.exp(-0.1)]]), np.array([[1 - np.exp(-0.1)]]),
    ...     np.ones((1, 1)), np.zeros((1, 1)), *([np.zeros((1, 1))] * 3), np.ones(1))
    >>> [round(float(v[0, 0]), 6) for v in d2c(ss, 0.1)]
    [-1.0, 1.0]
    """
    n, m = ss.B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:], aug[n:, n:] = ss.A, ss.B, np.eye(m)
    log = scipy.linalg.logm(aug)
    if np.iscomplexobj(log):
        if np.abs(log.imag).max() > 1e-8 * max(np.abs(log.real).max(), 1.0):
            raise DataError(
                "The linear model has a negative real eigenvalue: no continuous-time model "
                "samples to it. Fit in discrete time (time='discrete') or with a smaller dt."
            )
        log = log.real
    return log[:n, :n] / dt, log[:n, n:] / dt
