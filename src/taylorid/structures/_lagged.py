"""`LaggedStructure`: the lagged-output (NARX) form, a state space whose state is the lag window.

``y[k] = theta . phi(y[k-1..k-na], u[k-d..k-nb])``, simulated on its own outputs. Its
state is measured (the lags), so an init window gives it outright and the free run
starts after that window.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..basis._library import MonomialLibrary
from ..files._modelfile import MAX_DIMENSION, Fields
from ..simulation._kernels import COMPILED_KINDS, NO_KINDS
from ._base import add_param_jacobian, builtin, read_basis, read_mask, write_basis

__all__ = ["LaggedStructure"]


@builtin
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

    kind: ClassVar[str] = "lagged"
    has_hysteresis: ClassVar[bool] = False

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
        add_param_jacobian(dy, phi, self._r, self._c, 0)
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

    # ------------------------------------------------------------ the contract
    def run_start(self, init_window: int) -> int:
        """The init window's length: the state at that sample is the measured lag window,
        and before it the outputs are the measured ones."""
        return int(init_window)

    def min_init_window(self) -> int:
        """The fewest samples an init window needs: the longest lag."""
        return max(self.na, self.nb)

    def measured_state(self, U: np.ndarray, Y: np.ndarray, w: int) -> np.ndarray:
        """The lag window at sample ``w``: ``y[w-1..w-na]``, ``u[w-1..]``, all inside the
        init window (the row after it is never read)."""
        pad = lambda a: np.vstack([a[:w], np.zeros((1, a.shape[1]))])  # noqa: E731
        return self.lag_states(pad(U), pad(Y))[w]

    def kernel(self) -> str | None:
        """``"lagged"`` over monomials with compiled branch kinds if any (`COMPILED_KINDS`),
        else None (NumPy)."""
        plain = not self.lib.terms_
        return "lagged" if plain and set(self.branch_kinds) <= set(COMPILED_KINDS) else None

    def linear_states(self) -> int:
        """The order of the linear model this structure extends: its lag window."""
        return self.n

    def branch_shape(self) -> tuple[int, int]:
        """Branches here: the outputs they enter and the regressors their directions weigh."""
        return self.p, self.lib.n_features_in_

    @property
    def branch_kinds(self) -> tuple[str, ...]:
        """The kinds of the branches beside the Taylor terms (none here)."""
        return ()

    def kernel_arguments(self, Fb: Any, _G: Any = None) -> tuple[tuple, tuple]:
        """The compiled lagged kernel's arguments: the coefficients, basis, free entries, and
        where each regressor comes from (``zmap``: a window entry, or ``-1 - i`` for
        ``u_i[k]``), then the branches' (empty here)."""
        n, m, ny = self.n, self.m, self.na * self.p
        feed = bool(self.feedthrough and m and self.nb)
        zmap = np.r_[np.arange(ny), -1 - np.arange(m if feed else 0), np.arange(ny, n)]
        Theta, br = self.kernel_branches(Fb, len(zmap))
        ints = lambda a: np.ascontiguousarray(a, dtype=np.int64)  # noqa: E731
        body = (np.ascontiguousarray(Theta, dtype=float), ints(self.lib.powers_), ints(self._r),
                ints(self._c), ints(zmap), int(ny), int(self.nu_lags))  # fmt: skip
        return body, (br,)

    def kernel_branches(self, Theta: Any, over: int) -> tuple[np.ndarray, tuple]:
        """The coefficients and the kernel's (empty) branch arguments."""
        empty = (np.zeros((self.p, 0)), np.zeros((over, 0)), np.zeros(0), 0, 0, 0, NO_KINDS)
        return Theta, empty

    def equation_rows(self, theta: np.ndarray) -> list[tuple[str, np.ndarray, Any, int]]:
        """Each output's row of ``Theta`` over the lagged regressors' basis."""
        Theta = self.stacked_rows(self.split(theta)[0])
        return [("lagged", Theta[j], self.lib, j) for j in range(self.p)]

    def stacked_rows(self, Theta: Any) -> np.ndarray:
        """The output equation's coefficients as one matrix (the Taylor part alone here)."""
        return Theta

    def feature_names(
        self, states: list[str], us: list[str], ys: list[str]
    ) -> tuple[list[str], list[str]]:
        """The names of the basis columns over the regressors (one equation: both)."""
        names = self.lib.get_feature_names(self.regressor_names(ys, us))
        return names, names

    def coefficient_matrices(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``Theta`` (p, L), twice: the one equation is the state's and the output's."""
        Theta = self.unpack(theta)
        return Theta, Theta

    # -------------------------------------------------- what pruning may change
    def taylor_blocks(self) -> list[tuple[MonomialLibrary, np.ndarray, np.ndarray]]:
        """The Taylor coefficients ``theta`` starts with: ``(basis, rows, columns)`` of the
        free entries of ``Theta``."""
        return [(self.lib, self._r, self._c)]

    def branch_groups(self) -> list[np.ndarray]:
        """Indices of ``theta`` that remove one branch each when zeroed (none here)."""
        return []

    def with_taylor_zeroed(self, theta: np.ndarray, idx: np.ndarray) -> Any:
        """This structure with the Taylor coefficients ``idx`` fixed at zero."""
        Theta, free = self.unpack(theta), self.free.copy()
        Theta[self._r[idx], self._c[idx]] = 0.0
        free[self._r[idx], self._c[idx]] = False
        return dataclasses.replace(self, Theta0=Theta, free=free)

    def to_dict(self, theta: np.ndarray) -> dict[str, Any]:
        """The lags, the basis, the coefficients and their free entries, as JSON values."""
        return {
            "lags": [int(self.na), int(self.nb)],
            "feedthrough": bool(self.feedthrough),
            "basis": write_basis(self.lib),
            "coef": self.unpack(theta).tolist(),
            "free": self.free.astype(int).tolist(),
        }

    @classmethod
    def from_dict(cls, r: Fields, frame: dict[str, Any]) -> tuple[Any, np.ndarray]:
        """The lagged form a file's fields describe (`to_dict`'s inverse)."""
        return LaggedStructure.read_base(r, frame)

    @staticmethod
    def read_base(r: Fields, frame: dict[str, Any]) -> tuple[LaggedStructure, np.ndarray]:
        """The plain lagged form of a file's fields, each checked, and its ``theta``."""
        m, p, n = frame["m"], frame["p"], frame["n"]
        if r.has("hysteresis"):
            raise r.fail("hysteresis", "has no place in the lagged form (it is a latent state).")
        if frame["continuous"]:
            raise r.fail("lags", "need discrete time: the lag window steps on the samples.")
        na, nb = r.ints("lags", 2, 0, MAX_DIMENSION)
        if na < 1:
            raise r.fail("lags", "must have at least one output lag.")
        feed = r.flag("feedthrough") and nb > 0
        lib = read_basis(r, "basis")
        L = lib.n_output_features_
        if lib.n_features_in_ != na * p + nb * m:
            raise r.fail("basis", f"does not fit lags {[na, nb]} with {m} inputs, {p} outputs.")
        form = LaggedStructure(
            na, nb, m, p, lib, r.array("coef", (p, L)), read_mask(r, "free", (p, L)), feed
        )
        if form.n != n:
            raise r.fail("lags", f"give {form.n} states; the system names {n}.")
        return form, form.pack(form.Theta0)
