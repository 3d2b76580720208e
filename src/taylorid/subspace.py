"""Linear subspace identification (N4SID with CVA weighting) and the Kalman smoother.

The linear model is where a latent-state Taylor model starts: its state
sequence, smoothed from the measured inputs and outputs, is what the
polynomial terms are first fitted on (the paper's linear-algebra step, on
estimated states), and its matrices are the linear part that simulation-error
minimisation starts from.

The algorithm (Van Overschee and De Moor 1996; Larimore's canonical variate
weighting): block Hankel matrices of ``horizon`` past and future samples;
the oblique projection of the future outputs on the past along the future
inputs, by one least-squares regression; an SVD of its CVA-weighted form gives
the order (singular values) and a state estimate that is a linear function of
the past window; one more regression of ``[x[k+1]; y[k]]`` on ``[x[k]; u[k]]``
gives ``A, B, C, D`` and the noise covariances. Several records are stacked
column-wise, never joined end to end.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from .exceptions import DataError

__all__ = [
    "LinearStateSpace",
    "StabilityWarning",
    "kalman_smoother",
    "n4sid",
    "n4sid_orders",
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
        x = np.zeros((len(u), self.n_states))
        if x0 is not None:
            x[0] = x0
        Bu = u @ self.B.T
        for k in range(len(u) - 1):
            x[k + 1] = self.A @ x[k] + Bu[k]
        return x, x @ self.C.T + u @ self.D.T


def _hankel(a: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """Block Hankel matrix (rows * width, cols) of the signal ``a`` (K, width)."""
    return np.vstack([a[r : r + cols].T for r in range(rows)])


def n4sid(
    u: np.ndarray | Sequence[np.ndarray],
    y: np.ndarray | Sequence[np.ndarray],
    n: int | None = None,
    *,
    horizon: int = 10,
    max_order: int | None = None,
    radius: float = 0.9999,
) -> LinearStateSpace:
    """Identify a discrete-time linear state-space model from input-output records.

    Parameters
    ----------
    u, y : array (K, m) and (K, p), or lists of them (one per record)
        Inputs and outputs, time along axis 0. Scale them to comparable units
        first (unit standard deviation) for a well-weighted problem.
    n : int, optional
        State dimension. By default the largest gap in the log of the
        canonical correlations, up to ``max_order``.
    horizon : int
        Block rows of the past and future Hankel matrices (``i``); the order
        can be at most ``horizon * p``.
    max_order : int, optional
        The largest order considered when ``n`` is chosen from the data.
    radius : float
        Eigenvalues of ``A`` outside this radius are reflected inside it
        (with a `StabilityWarning`) before ``B`` and ``D`` are solved, since
        an unstable ``A`` makes the output-error step overflow.

    Returns
    -------
    LinearStateSpace

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> u = rng.normal(size=(4000, 1))
    >>> true = LinearStateSpace(np.array([[0.9, 0.2], [-0.2, 0.9]]), np.array([[1.0], [0.0]]),
    ...     np.array([[1.0, 0.5]]), np.zeros((1, 1)), *([np.zeros((2, 2))] * 3), np.ones(2))
    >>> _, y = true.simulate(u)
    >>> est = n4sid(u, y, 2)
    >>> np.sort_complex(np.linalg.eigvals(est.A)).round(4)
    array([0.9-0.2j, 0.9+0.2j])
    """
    proj = _Projection(u, y, horizon)
    sv = proj.sv
    if n is None:
        top = min(max_order or len(sv) - 1, len(sv) - 1)
        logs = np.log(np.maximum(sv[: top + 1], 1e-300))
        n = int(np.argmax(logs[:-1] - logs[1:]) + 1)
    return proj.model(int(n), radius)


def n4sid_orders(
    u: np.ndarray | Sequence[np.ndarray],
    y: np.ndarray | Sequence[np.ndarray],
    orders: Sequence[int],
    *,
    horizon: int = 10,
    radius: float = 0.9999,
) -> dict[int, LinearStateSpace]:
    """`n4sid` for several orders at the cost of one projection and one SVD.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> u = rng.normal(size=(2000, 1)); y = np.convolve(u[:, 0], 0.8 ** np.arange(50))[:2000]
    >>> models = n4sid_orders(u, y, [1, 2])
    >>> round(float(models[1].A[0, 0]), 3)
    0.8
    """
    proj = _Projection(u, y, horizon)
    return {int(n): proj.model(int(n), radius) for n in orders}


class _Projection:
    """The CVA-weighted oblique projection of one data set, from which every order follows."""

    def __init__(self, u: Any, y: Any, horizon: int) -> None:
        self.us = [np.asarray(a, float).reshape(len(a), -1) for a in ([u] if _one(u) else u)]
        self.ys = [np.asarray(a, float).reshape(len(a), -1) for a in ([y] if _one(y) else y)]
        i = int(horizon)
        self._check(i)
        us, ys = self.us, self.ys
        m, p = us[0].shape[1], ys[0].shape[1]
        blocks = []
        for uu, yy in zip(us, ys, strict=True):
            j = len(uu) - 2 * i + 1
            U, Y = _hankel(uu, 2 * i, j), _hankel(yy, 2 * i, j)
            blocks.append(
                (U[: i * m], U[i * m :], Y[: i * p], Y[i * p :], uu[i : i + j], yy[i : i + j])
            )
        Up, Uf, Yp, Yf = (np.hstack([b[q] for b in blocks]) for q in range(4))
        self.Uk, self.Yk = (np.vstack([b[q] for b in blocks]) for q in (4, 5))
        self.Wp = Wp = np.vstack([Up, Yp])
        # Oblique projection: regress Yf on [Uf; Wp]; the Wp part is O_i = L_w Wp.
        coef = np.linalg.lstsq(np.vstack([Uf, Wp]).T, Yf.T, rcond=None)[0]
        self.Lw = coef[Uf.shape[0] :].T  # (i p, i (m + p))
        # CVA weighting: W1 = (Yf Pi_Uf^perp Yf^T)^(-1/2); right factor from Wp Pi_Uf^perp.
        Ef = Yf.T - Uf.T @ np.linalg.lstsq(Uf.T, Yf.T, rcond=None)[0]
        Wr = Wp.T - Uf.T @ np.linalg.lstsq(Uf.T, Wp.T, rcond=None)[0]
        ncol = Ef.shape[0]
        self.W1 = _inv_sqrt(Ef.T @ Ef / ncol)
        Rw = np.linalg.qr(Wr / np.sqrt(ncol), mode="r")
        self.Usv, self.sv, _ = np.linalg.svd(self.W1 @ self.Lw @ Rw.T, full_matrices=False)
        self.ends = np.cumsum([b[0].shape[1] for b in blocks])
        self.m, self.p = m, p

    def _check(self, i: int) -> None:
        us, ys = self.us, self.ys
        if len(us) != len(ys):
            raise DataError(f"n4sid: {len(us)} input records but {len(ys)} output records.")
        m, p = us[0].shape[1], ys[0].shape[1]
        if i < 1:
            raise DataError(f"n4sid: horizon must be at least 1, got {i}.")
        for r, (uu, yy) in enumerate(zip(us, ys, strict=True)):
            if len(uu) != len(yy):
                raise DataError(
                    f"n4sid: record {r} has {len(uu)} input samples but {len(yy)} output samples."
                )
            if len(uu) - 2 * i + 1 < 2 * i * (m + p):
                raise DataError(
                    f"n4sid: record {r} has {len(uu)} samples, too few for horizon {i} "
                    f"(need at least {2 * i * (m + p) + 2 * i - 1}); use a smaller horizon."
                )

    def model(self, n: int, radius: float) -> LinearStateSpace:
        """The order-``n`` model: ``A, C`` from the observability matrix, ``B, D`` by
        output error."""
        sv, Usv, W1, p, m = self.sv, self.Usv, self.W1, self.p, self.m
        if not 1 <= n <= len(sv):
            raise DataError(
                f"n4sid: the order must be between 1 and {len(sv)} (horizon x outputs)."
            )
        # Observability matrix Gamma = W1^-1 U S^(1/2): C its first block row, A by
        # shift invariance.
        G = np.linalg.solve(W1, Usv[:, :n] * np.sqrt(sv[:n]))
        C = G[:p]
        A0 = np.linalg.lstsq(G[:-p], G[p:], rcond=None)[0]
        A = _stable(A0, radius)
        # B, D and each record's initial state by least squares on the simulated output,
        # which is linear in them: the output error, not the equation error, is what counts.
        B, D = _output_error_bd(A, C, self.us, self.ys)
        # Noise covariances from the state estimates x = Gamma^+ O_i (same basis as Gamma).
        M = (Usv[:, :n] / np.sqrt(sv[:n])).T @ W1 @ self.Lw
        X = (M @ self.Wp).T  # (columns, n): consecutive columns are consecutive times
        w, v = [], []
        for a, bnd in zip(np.r_[0, self.ends[:-1]], self.ends, strict=True):
            xk, uk = X[a : bnd - 1], self.Uk[a : bnd - 1]
            w.append(X[a + 1 : bnd] - xk @ A.T - uk @ B.T)
            v.append(self.Yk[a : bnd - 1] - xk @ C.T - uk @ D.T)
        res = np.hstack([np.vstack(w), np.vstack(v)])
        cov = res.T @ res / max(len(res) - n - m, 1)
        Q, R, S = cov[:n, :n], cov[n:, n:], cov[:n, n:]
        return LinearStateSpace(A, B, C, D, Q, R, S, sv, stabilised=A is not A0)


def _output_error_bd(
    A: np.ndarray, C: np.ndarray, us: list[np.ndarray], ys: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """``B, D`` minimising the simulated output's error, given ``A, C`` (x0 free per record)."""
    n, p, m = A.shape[0], C.shape[0], us[0].shape[1]
    rows, rhs = [], []
    for r, (u, y) in enumerate(zip(us, ys, strict=True)):
        K = len(u)
        # Z[k] = sum_{l<k} A^(k-1-l) (I kron u[l]): y depends on vec(B) through C Z[k].
        Z = np.zeros((K, n, n * m))
        Ak = np.zeros((K, n, n))  # A^k for the initial state
        Ak[0] = np.eye(n)
        drive = np.einsum("kj,ab->kajb", u, np.eye(n)).reshape(K, n, m * n)
        for k in range(K - 1):
            Z[k + 1] = A @ Z[k] + drive[k]
            Ak[k + 1] = A @ Ak[k]
        regB = np.einsum("pn,knq->kpq", C, Z)  # (K, p, n m), vec(B) column-major in (n, m)
        regD = np.einsum("km,pq->kpqm", u, np.eye(p)).reshape(K, p, p * m)
        regX = np.zeros((K, p, n * len(us)))
        regX[:, :, r * n : (r + 1) * n] = np.einsum("pn,knq->kpq", C, Ak)
        rows.append(np.concatenate([regB, regD, regX], axis=2).reshape(K * p, -1))
        rhs.append(y.reshape(-1))
    theta = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    B = theta[: n * m].reshape(m, n).T
    D = theta[n * m : n * m + p * m].reshape(p, m)
    return B, D


def _one(a: object) -> bool:
    return isinstance(a, np.ndarray) or not isinstance(a, list | tuple)


def _inv_sqrt(Mx: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh((Mx + Mx.T) / 2)
    w = np.maximum(w, 1e-12 * max(float(w.max()), 1e-300))
    return (V / np.sqrt(w)) @ V.T


def _stable(A: np.ndarray, radius: float) -> np.ndarray:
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
    A = _stable(ss.A, radius)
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
    Pf = P - Kf @ C @ P
    J = Pf @ A.T @ np.linalg.inv(P)
    K = len(u)
    xp = np.zeros((K, n))  # predicted
    xf = np.zeros((K, n))  # filtered
    e = y - u @ D.T
    Bu = u @ B.T
    for k in range(K):
        xf[k] = xp[k] + Kf @ (e[k] - C @ xp[k])
        if k + 1 < K:
            xp[k + 1] = A @ xf[k] + Bu[k]
    xs = xf.copy()
    for k in range(K - 2, -1, -1):
        xs[k] = xf[k] + J @ (xs[k + 1] - xp[k + 1])
    return xs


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
