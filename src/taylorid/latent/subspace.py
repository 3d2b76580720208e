"""Linear subspace identification (N4SID with CVA weighting) and the Kalman smoother.

The linear model is where a latent-state Taylor model starts: its state
sequence, smoothed from the measured inputs and outputs, is what the
polynomial terms are first fitted on (the paper's linear-algebra step, on
estimated states), and its matrices are the linear part that simulation-error
minimisation starts from.

The algorithm (Van Overschee and De Moor 1996; Larimore's canonical variate
weighting): block Hankel matrices of ``horizon`` past and future samples; the
oblique projection of the future outputs on the past along the future inputs
and the CVA weights, all read off one QR factorisation of the data; an SVD of
the weighted projection gives the order (singular values) and the observability
matrix, hence ``A`` and ``C``; ``B``, ``D`` follow by output error, and the
noise covariances from the state estimates. Several records are stacked
column-wise, never joined end to end.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import fft as sp_fft

from ..exceptions import DataError
from ..simulation._kernels import lti_recursion
from ..simulation._linear import (
    LinearStateSpace,
    StabilityWarning,
    kalman_smoother,
    reflect_unstable,
)

__all__ = [
    "LinearStateSpace",
    "StabilityWarning",
    "kalman_smoother",
    "n4sid",
    "n4sid_orders",
    "projection",
    "projection_bytes",
]


def _hankel_rows(a: np.ndarray, first: int, last: int, cols: int) -> np.ndarray:
    """Block rows ``first`` to ``last - 1`` of the block Hankel matrix of ``a`` (K, width)
    with ``cols`` columns, transposed (cols, (last - first) * width): row ``k`` is
    ``a[k + first], ..., a[k + last - 1]``."""
    win = np.lib.stride_tricks.sliding_window_view(a[first : cols + last - 1], last - first, 0)
    return win.transpose(0, 2, 1).reshape(cols, -1)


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
    proj = projection(u, y, horizon)
    return {int(n): proj.model(int(n), radius) for n in orders}


def projection(u: Any, y: Any, horizon: int) -> _Projection:
    """The subspace step's projection for one horizon: ``.model(n, radius)`` for any order.

    Orders up to ``.max_order`` (horizon times outputs) follow from it at the cost of
    a small least-squares problem each, so an order search projects once per horizon.
    """
    return _Projection(u, y, horizon)


def projection_bytes(n_samples: int, horizon: int, m: int, p: int) -> float:
    """About the largest arrays of one projection: the Hankel blocks and their copies."""
    return 8.0 * 6 * 2 * horizon * (m + p) * n_samples


class _Projection:
    """The CVA-weighted oblique projection of one data set, from which every order follows."""

    def __init__(self, u: Any, y: Any, horizon: int) -> None:
        self.us = [np.asarray(a, float).reshape(len(a), -1) for a in ([u] if _one(u) else u)]
        self.ys = [np.asarray(a, float).reshape(len(a), -1) for a in ([y] if _one(y) else y)]
        i = int(horizon)
        self._check(i)
        us, ys = self.us, self.ys
        m, p = us[0].shape[1], ys[0].shape[1]
        a, b = i * m, i * (m + p)  # Uf's columns, then Wp's = [Up, Yp]'s, then Yf's
        # One row per Hankel column (the data matrix transposed), records stacked:
        # [Uf, Up, Yp, Yf], the past in Wp's order.
        lens = [len(uu) - 2 * i + 1 for uu in us]
        Z = np.vstack([
            np.hstack([_hankel_rows(uu, i, 2 * i, j), _hankel_rows(uu, 0, i, j),
                       _hankel_rows(yy, 0, i, j), _hankel_rows(yy, i, 2 * i, j)])
            for uu, yy, j in zip(us, ys, lens, strict=True)
        ])  # fmt: skip
        self.Uk = np.vstack([uu[i : i + j] for uu, j in zip(us, lens, strict=True)])
        self.Yk = np.vstack([yy[i : i + j] for yy, j in zip(ys, lens, strict=True)])
        self.Wp = Z[:, a : a + b].T
        ncol = len(Z)
        # The three regressions of the method are read off one QR factorisation Z = Q R:
        # Yf on [Uf, Wp] (the oblique projection's Wp part, O_i = L_w Wp), and Yf and Wp on
        # Uf (CVA's weights: W1 from Yf's residual, the right factor from Wp's). With Z's
        # columns Q R, each is the same least-squares problem on blocks of R, solved with the
        # tall problem's own rank threshold, so that nearly dependent data (noise-free
        # outputs, whose Hankel matrix has the order's rank) are truncated as before.
        R = np.linalg.qr(Z, mode="r")
        rcond = np.finfo(float).eps * max(ncol, a + b)
        ab = slice(0, a + b)
        coef = np.linalg.lstsq(R[ab, ab], R[ab, a + b :], rcond=rcond)[0]
        self.Lw = coef[a:].T  # (i p, i (m + p))
        R11, R12, R13 = R[:a, :a], R[:a, a : a + b], R[:a, a + b :]
        e_top = R13 - R11 @ np.linalg.lstsq(R11, R13, rcond=rcond)[0]  # Yf's residual on Uf
        e_rest = R[a:, a + b :]  # (its part orthogonal to Uf's columns)
        self.W1 = _inv_sqrt((e_top.T @ e_top + e_rest.T @ e_rest) / ncol)
        w_top = R12 - R11 @ np.linalg.lstsq(R11, R12, rcond=rcond)[0]  # Wp's residual on Uf
        Rw = np.linalg.qr(np.vstack([w_top, R[a : a + b, a : a + b]]) / np.sqrt(ncol), mode="r")
        self.Usv, self.sv, _ = np.linalg.svd(self.W1 @ self.Lw @ Rw.T, full_matrices=False)
        self.ends = np.cumsum(lens)
        self.m, self.p = m, p
        self.max_order = len(self.sv) - 1
        self._spectra: list | None = None  # the inputs' spectra, on the first model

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
        A = reflect_unstable(A0, radius)
        # B, D and each record's initial state by least squares on the simulated output,
        # which is linear in them: the output error, not the equation error, is what counts.
        if self._spectra is None:
            self._spectra = _input_spectra(self.us)
        B, D = _output_error_bd(A, C, self.us, self.ys, self._spectra)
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
    A: np.ndarray, C: np.ndarray, us: list[np.ndarray], ys: list[np.ndarray], spectra: list
) -> tuple[np.ndarray, np.ndarray]:
    """``B, D`` minimising the simulated output's error, given ``A, C`` (x0 free per record).

    The simulated output is linear in ``B``, ``D`` and each record's ``x0``: with the
    Markov parameters ``H[t] = C A^t``, ``y[k] = H[k] x0 + sum_(l<k) H[k-1-l] B u[l]
    + D u[l]``. ``H`` is one recursion of ``p x n`` per sample, and its convolutions
    with the inputs are products of spectra (``spectra``: `_input_spectra`, computed
    once per record for every order), so an order costs ``K n p`` and FFTs of
    ``n p`` columns instead of a recursion of ``n x n (m + 1)`` matrices per sample.
    """
    n, p, m = A.shape[0], C.shape[0], us[0].shape[1]
    rows, rhs = [], []
    for r, (u, y, (L, U)) in enumerate(zip(us, ys, spectra, strict=True)):
        K = len(u)
        H = lti_recursion(A.T, np.zeros((K, n, p)), C.T).transpose(0, 2, 1)  # (K, p, n)
        prod = sp_fft.rfft(H, L, axis=0)[:, :, None, :] * U[:, None, :, None]
        regB = np.zeros((K, p, m, n))  # vec(B) column-major in (n, m): index j n + i
        regB[1:] = sp_fft.irfft(prod, L, axis=0)[: K - 1]
        regD = np.einsum("km,pq->kpqm", u, np.eye(p)).reshape(K, p, p * m)
        regX = np.zeros((K, p, n * len(us)))
        regX[:, :, r * n : (r + 1) * n] = H
        rows.append(
            np.concatenate([regB.reshape(K, p, m * n), regD, regX], axis=2).reshape(K * p, -1)
        )
        rhs.append(y.reshape(-1))
    theta = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    B = theta[: n * m].reshape(m, n).T
    D = theta[n * m : n * m + p * m].reshape(p, m)
    return B, D


def _input_spectra(us: list[np.ndarray]) -> list[tuple[int, np.ndarray]]:
    """Each record's FFT length (a linear convolution's, ``2 K - 1`` or more) and its
    inputs' real spectra at that length: what every order's `_output_error_bd` shares."""
    out = []
    for u in us:
        L = sp_fft.next_fast_len(2 * len(u) - 1, real=True)
        out.append((L, sp_fft.rfft(u, L, axis=0)))
    return out


def _one(a: object) -> bool:
    return isinstance(a, np.ndarray) or not isinstance(a, list | tuple)


def _inv_sqrt(Mx: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh((Mx + Mx.T) / 2)
    w = np.maximum(w, 1e-12 * max(float(w.max()), 1e-300))
    return (V / np.sqrt(w)) @ V.T
