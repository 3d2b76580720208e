"""Model structures: the parametrised equations of a `TaylorSystem`, one step with exact Jacobians.

A structure maps a parameter vector ``theta`` to the state and output equations and
gives, for a batch of ``B`` states, the next state (or, stepped on the sample grid,
the state derivative integrated over one sample), the output, and their Jacobians
with respect to the state and to ``theta``. `taylorid.dynamics.simulate_windows`
propagates these as forward sensitivities, so the simulation error's gradient is
exact: no finite differences. `Structure` is the contract every structure keeps.

- `StateSpaceStructure`: states (latent or measured), ``x[k+1] = F phi(x, u)`` (discrete) or
  ``x' = F phi(x, u)`` (continuous, RK4 on the sample grid with the input held),
  ``y = G psi(x, u)``; ``phi``, ``psi`` are Taylor bases whose degree-1 block is
  the linear part ``[A B]`` and ``[C D]``.
- `LaggedStructure`: the lagged-output (NARX) form ``y[k] = theta . phi(y[k-1..k-na],
  u[k-d..k-nb])``, simulated on its own outputs: a state-space form whose state
  is the lag window.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..basis._library import MonomialLibrary
from .simulation import rk4_sensitivity_step

__all__ = ["LaggedStructure", "StateSpaceStructure", "Structure"]


@runtime_checkable
class Structure(Protocol):
    """What a model structure gives: dimensions, parameters and exact one-step Jacobians.

    ``n``, ``m``, ``p`` are the numbers of states, inputs and outputs; ``n_params``
    the length of ``theta``. ``continuous`` says whether `rate` is a derivative
    (stepped by `evaluate` on the sample grid) or the next state.
    """

    n: int
    m: int
    p: int
    n_params: int
    continuous: bool

    def split(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The state equation's and the output equation's coefficient matrices."""
        ...

    def evaluate(self, x, S, u, sa, oa):
        """``y``, ``dy``, ``x_next``, ``S_next`` for a batch (sensitivities when ``S`` given)."""
        ...

    def rate(self, x: np.ndarray, u: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """``f(x, u)``: the derivative (continuous) or the next state (discrete), (B, n)."""
        ...

    def output(self, x: np.ndarray, u: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """``g(x, u)`` (B, p)."""
        ...

    def jacobians(
        self, x: np.ndarray, u: np.ndarray, theta: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Exact ``f_x`` (B, n, n), ``f_u`` (B, n, m), ``g_x`` (B, p, n), ``g_u`` (B, p, m)."""
        ...


def _add_param_jacobian(out: np.ndarray, phi: np.ndarray, rows, cols, offset: int) -> None:
    """Add d(M phi)_i / d(theta) in place, theta being the free entries (rows, cols) of M."""
    out[:, rows, offset + np.arange(len(rows))] += phi[:, cols]


@dataclass
class StateSpaceStructure:
    """``x+ = F phi([x, u])`` or ``x' = F phi([x, u])``; ``y = G psi([x, u])``.

    ``free_f`` and ``free_g`` mark the entries of ``F`` (n, Lf) and ``G`` (p, Lg)
    that are parameters; the others stay at the values of ``F0``, ``G0``.
    """

    n: int
    m: int
    p: int
    lib_f: MonomialLibrary
    lib_g: MonomialLibrary
    F0: np.ndarray
    G0: np.ndarray
    free_f: np.ndarray
    free_g: np.ndarray
    continuous: bool = False
    dt: float = 1.0
    substeps: int = 1
    feedthrough: bool = True

    def __post_init__(self) -> None:
        self._rf, self._cf = np.nonzero(self.free_f)
        self._rg, self._cg = np.nonzero(self.free_g)
        self.n_params = len(self._rf) + len(self._rg)

    # ---------------------------------------------------------------- params
    def pack(self, F: np.ndarray, G: np.ndarray) -> np.ndarray:
        return np.concatenate([F[self._rf, self._cf], G[self._rg, self._cg]])

    def unpack(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        F, G = self.F0.copy(), self.G0.copy()
        k = len(self._rf)
        F[self._rf, self._cf] = theta[:k]
        G[self._rg, self._cg] = theta[k : k + len(self._rg)]
        return F, G

    def split(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The state equation's and the output equation's coefficients."""
        return self.unpack(theta)

    # ------------------------------------------------------------- equations
    def _z(self, x: np.ndarray, u: np.ndarray, feed: bool) -> np.ndarray:
        return np.hstack([x, u]) if feed and self.m else x

    @property
    def _shared_basis(self) -> bool:
        """Whether f and g use one basis over one argument (one evaluation serves both)."""
        return (
            self.feedthrough
            and self.lib_f.degrees_ == self.lib_g.degrees_
            and self.lib_f.n_features_in_ == self.lib_g.n_features_in_
            and not self.lib_f.terms_
            and not self.lib_g.terms_
        )

    def rate_sensitivity(self, x, u, F, S, basis=None):
        """``F phi(x, u)`` (B, n) and, given ``S``, its sensitivity ``f_x S + f_theta``.

        ``theta`` here is the free entries of ``F`` (then of ``G``); ``basis`` is
        ``phi`` and its Jacobian at ``(x, u)`` when already evaluated.
        """
        jac = S is not None
        phi, dphi = basis or self.lib_f.transform_jacobian(
            self._z(x, u, True), jacobian=jac, check=False
        )
        v = phi @ F.T
        if not jac:
            return v, None
        fx = np.einsum("il,blj->bij", F, dphi[:, :, : self.n])
        dv = fx @ S
        _add_param_jacobian(dv, phi, self._rf, self._cf, 0)
        return v, dv

    def evaluate(self, x, S, u, F, G):
        """Output at ``(x, u)`` and the next state, with sensitivities when ``S`` is given.

        Returns ``y`` (B, p), ``dy`` (B, p, P), ``x_next`` (B, n), ``S_next``.
        """
        jac = S is not None
        zf = self._z(x, u, True)
        basis_f = self.lib_f.transform_jacobian(zf, jacobian=jac, check=False)
        if self._shared_basis:
            psi, dpsi = basis_f
        else:
            psi, dpsi = self.lib_g.transform_jacobian(
                self._z(x, u, self.feedthrough), jacobian=jac, check=False
            )
        y = psi @ G.T
        dy = None
        if jac:
            gx = np.einsum("il,blj->bij", G, dpsi[:, :, : self.n])
            dy = gx @ S
            _add_param_jacobian(dy, psi, self._rg, self._cg, len(self._rf))
        if not self.continuous:
            xn, Sn = self.rate_sensitivity(x, u, F, S, basis_f)
            return y, dy, xn, Sn
        h = self.dt / self.substeps
        first = [basis_f]  # the basis at (x, u), evaluated above, serves the first stage

        def rate(xs: np.ndarray, us: np.ndarray, Ss: np.ndarray | None) -> tuple:
            return self.rate_sensitivity(xs, us, F, Ss, first.pop() if first else None)

        for _ in range(self.substeps):  # the input held over the sample (zero-order hold)
            x, S = rk4_sensitivity_step(rate, x, S, h, u, u, u)
        return y, dy, x, S

    # -------------------------------------------------------- point queries
    def rate(self, x: np.ndarray, u: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """``F phi(x, u)`` (B, n): the derivative (continuous) or the next state."""
        return self.rate_sensitivity(x, u, self.split(theta)[0], None)[0]

    def output(self, x: np.ndarray, u: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """``G psi(x, u)`` (B, p)."""
        _, G = self.unpack(theta)
        psi = self.lib_g.transform_jacobian(self._z(x, u, self.feedthrough), jacobian=False)[0]
        return psi @ G.T

    def jacobians(
        self, x: np.ndarray, u: np.ndarray, theta: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Exact ``f_x``, ``f_u``, ``g_x``, ``g_u`` from the bases' Jacobians, (B, ., .)."""
        F, G = self.unpack(theta)
        n, m = self.n, self.m
        dphi = self.lib_f.transform_jacobian(self._z(x, u, True), check=False)[1]
        J = np.einsum("il,blj->bij", F, dphi)
        feed = self.feedthrough and m > 0
        dpsi = self.lib_g.transform_jacobian(self._z(x, u, self.feedthrough), check=False)[1]
        Jg = np.einsum("il,blj->bij", G, dpsi)
        gu = Jg[:, :, n:] if feed else np.zeros((len(x), self.p, m))
        return J[:, :, :n], J[:, :, n:], Jg[:, :, :n], gu


@dataclass
class LaggedStructure:
    """Lagged-output form: ``y[k] = Theta phi(y[k-1..k-na], u[k-d..k-nb])``, d = 0 or 1.

    The state is the lag window ``[y[k-1], ..., y[k-na], u[k-1], ..., u[k-nb+d]]``
    (each ``y`` entry ``p`` wide, each ``u`` entry ``m`` wide); ``feedthrough``
    (d = 0) puts ``u[k]`` in the regressors. ``free`` marks the entries of
    ``Theta`` (p, L) that are parameters (term selection leaves the others 0).
    """

    na: int
    nb: int
    m: int
    p: int
    lib: MonomialLibrary
    Theta0: np.ndarray
    free: np.ndarray
    feedthrough: bool = True

    def __post_init__(self) -> None:
        self._r, self._c = np.nonzero(self.free)
        self.n_params = len(self._r)
        self.nu_lags = self.nb - 1 if self.feedthrough else self.nb
        self.n = self.na * self.p + self.nu_lags * self.m

    def pack(self, Theta: np.ndarray) -> np.ndarray:
        return Theta[self._r, self._c]

    def unpack(self, theta: np.ndarray) -> np.ndarray:
        Theta = self.Theta0.copy()
        Theta[self._r, self._c] = theta[: len(self._r)]  # a subclass may append parameters
        return Theta

    def split(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Theta = self.unpack(theta)
        return Theta, Theta

    def lag_states(self, U: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """The lag window at every sample of a record (zeros before its first sample)."""
        K, p, m = len(Y), self.p, self.m
        X = np.zeros((K, self.n))
        for i in range(1, self.na + 1):
            X[i:, (i - 1) * p : i * p] = Y[: K - i]
        ny = self.na * p
        for i in range(1, self.nu_lags + 1):
            X[i:, ny + (i - 1) * m : ny + i * m] = U[: K - i]
        return X

    def state_names(self, ys: list[str], us: list[str]) -> list[str]:
        """Names of the lag-window entries, e.g. ``y[k-1]``."""
        out = [f"{nm}[k-{i}]" for i in range(1, self.na + 1) for nm in ys]
        return out + [f"{nm}[k-{i}]" for i in range(1, self.nu_lags + 1) for nm in us]

    def regressor_names(self, ys: list[str], us: list[str]) -> list[str]:
        """Names of the basis variables, in `regressors` order."""
        out = [f"{nm}[k-{i}]" for i in range(1, self.na + 1) for nm in ys]
        if self.feedthrough and self.m and self.nb:
            out += [f"{nm}[k]" for nm in us]
        return out + [f"{nm}[k-{i}]" for i in range(1, self.nu_lags + 1) for nm in us]

    def regressors(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The basis variables: ``[y lags, u[k] (feedthrough), u lags]``."""
        ny = self.na * self.p
        parts = [x[:, :ny]]
        if self.feedthrough and self.m and self.nb:
            parts.append(u)
        parts.append(x[:, ny:])
        return np.hstack(parts)

    def evaluate(self, x, S, u, Theta, _Theta=None):
        """Output ``y[k]`` and the shifted window, with sensitivities when ``S`` is given."""
        jac = S is not None
        phi, dphi = self.lib.transform_jacobian(self.regressors(x, u), jacobian=jac, check=False)
        y = phi @ Theta.T
        ny, p, m = self.na * self.p, self.p, self.m
        xn = np.empty_like(x)
        xn[:, :p] = y
        xn[:, p:ny] = x[:, : ny - p]
        if self.nu_lags:
            xn[:, ny : ny + m] = u
            xn[:, ny + m :] = x[:, ny : self.n - m]
        if not jac:
            return y, None, xn, None
        dz = np.einsum("il,blj->bij", Theta, dphi)  # (B, p, nz)
        shift = self.m if (self.feedthrough and self.m and self.nb) else 0
        gx = np.concatenate([dz[:, :, :ny], dz[:, :, ny + shift :]], axis=2)
        dy = gx @ S
        _add_param_jacobian(dy, phi, self._r, self._c, 0)
        Sn = np.empty_like(S)
        Sn[:, :p] = dy
        Sn[:, p:ny] = S[:, : ny - p]
        if self.nu_lags:
            Sn[:, ny : ny + m] = 0.0
            Sn[:, ny + m :] = S[:, ny : self.n - m]
        return y, dy, xn, Sn

    # -------------------------------------------------------- point queries
    continuous = False  # the lag window steps in discrete time

    def rate(self, x: np.ndarray, u: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """The next lag window (B, n)."""
        return self.evaluate(x, None, u, *self.split(theta))[2]

    def output(self, x: np.ndarray, u: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """``y[k]`` (B, p) from the window at ``k`` and ``u[k]``."""
        return self.evaluate(x, None, u, *self.split(theta))[0]

    def jacobians(
        self, x: np.ndarray, u: np.ndarray, theta: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Exact Jacobians of the window shift and of ``y[k]``, (B, ., .)."""
        Theta = self.unpack(theta)
        B, p, m, n = len(x), self.p, self.m, self.n
        ny = self.na * p
        dphi = self.lib.transform_jacobian(self.regressors(x, u), check=False)[1]
        dz = np.einsum("il,blj->bij", Theta, dphi)  # (B, p, nz)
        shift = m if (self.feedthrough and m and self.nb) else 0
        gx = np.concatenate([dz[:, :, :ny], dz[:, :, ny + shift :]], axis=2)
        gu = dz[:, :, ny : ny + shift] if shift else np.zeros((B, p, m))
        fx = np.zeros((B, n, n))
        fu = np.zeros((B, n, m))
        fx[:, :p], fu[:, :p] = gx, gu
        fx[:, np.arange(p, ny), np.arange(ny - p)] = 1.0  # y lags shift down
        if self.nu_lags:
            fu[:, ny : ny + m] = np.eye(m)
            fx[:, np.arange(ny + m, n), np.arange(ny, n - m)] = 1.0
        return fx, fu, gx, gu
