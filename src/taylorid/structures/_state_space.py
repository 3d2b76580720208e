"""`StateSpaceStructure`: ``x+ = F phi(x, u)`` (or ``x' = F phi``), ``y = G psi(x, u)``.

States (latent or measured), ``x[k+1] = F phi(x, u)`` (discrete) or ``x' = F phi(x, u)``
(continuous, RK4 on the sample grid with the input held), ``y = G psi(x, u)``; ``phi``,
``psi`` are Taylor bases whose degree-1 block is the linear part ``[A B]`` and ``[C D]``.
One step with exact Jacobians: `taylorid.simulation.simulate_windows` propagates them as
forward sensitivities, so the simulation error's gradient is exact.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..basis._library import MonomialLibrary
from ..files._modelfile import MAX_DIMENSION, Fields
from ..simulation._integrate import rk4_sensitivity_step
from ..simulation._kernels import COMPILED_KINDS, NO_KINDS
from ._base import add_param_jacobian, builtin, read_basis, read_mask, write_basis

__all__ = ["StateSpaceStructure"]


@builtin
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

    kind: ClassVar[str] = "state-space"
    has_hysteresis: ClassVar[bool] = False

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
        add_param_jacobian(dv, phi, self._rf, self._cf, 0)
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
            add_param_jacobian(dy, psi, self._rg, self._cg, len(self._rf))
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

    # ------------------------------------------------------------ the contract
    def run_start(self, init_window: int) -> int:
        """0: the init window estimates the state at sample 0, and the run starts there."""
        return 0

    def min_init_window(self) -> int:
        """The fewest samples an init window needs: the states."""
        return self.n

    def measured_state(self, U: np.ndarray, Y: np.ndarray, w: int) -> None:
        """None: the states are latent, an init window only constrains them."""
        return None

    def kernel(self) -> str | None:
        """``"state"`` over monomial bases with compiled branch kinds if any (`COMPILED_KINDS`),
        else None (NumPy)."""
        plain = not self.lib_f.terms_ and not self.lib_g.terms_
        return "state" if plain and set(self.branch_kinds) <= set(COMPILED_KINDS) else None

    def linear_states(self) -> int:
        """The order of the linear model this structure extends: its states."""
        return self.n

    def branch_shape(self) -> tuple[int, int]:
        """Branches here: the states they enter and the ``[x, u]`` their directions weigh."""
        return self.n, self.n + self.m

    @property
    def branch_kinds(self) -> tuple[str, ...]:
        """The kinds of the branches beside the Taylor terms (none here)."""
        return ()

    def kernel_arguments(self, F: Any, G: np.ndarray) -> tuple[tuple, tuple]:
        """The compiled state kernel's arguments for this structure: its coefficients,
        bases and free entries, then its branches' and its hysteresis' (empty here)."""
        m = self.m
        hy = self.kernel_hysteresis(F)
        F, br = self.kernel_branches(F)
        ints = lambda a: np.ascontiguousarray(a, dtype=np.int64)  # noqa: E731
        body = (np.ascontiguousarray(F, dtype=float), np.ascontiguousarray(G, dtype=float),
                ints(self.lib_f.powers_), ints(self.lib_g.powers_), ints(self._rf),
                ints(self._cf), ints(self._rg), ints(self._cg), bool(self.feedthrough and m),
                bool(self.continuous), float(self.dt / self.substeps),
                int(self.substeps))  # fmt: skip
        return body, (br, hy)

    def kernel_branches(self, F: Any) -> tuple[np.ndarray, tuple]:
        """The coefficient matrix and the kernel's (empty) branch arguments."""
        rows, over = self.n, self.n + self.m
        return F, (np.zeros((rows, 0)), np.zeros((over, 0)), np.zeros(0), 0, 0, 0, NO_KINDS)

    def kernel_hysteresis(self, F: Any) -> tuple:
        """The kernel's (absent) hysteresis arguments."""
        return (False, np.zeros(self.n + self.m), 0.0, 0.0, 0, 0)

    def equation_rows(self, theta: np.ndarray) -> list[tuple[str, np.ndarray, Any, int]]:
        """Each state's row of ``F`` over ``lib_f`` (with the branches' weights last), then
        each output's row of ``G`` over ``lib_g``."""
        F, G = self.split(theta)
        F = self.stacked_rows(F)
        rows = [("state", F[i], self.lib_f, i) for i in range(self.n)]
        return rows + [("output", G[j], self.lib_g, self.n + j) for j in range(self.p)]

    def stacked_rows(self, F: Any) -> np.ndarray:
        """The state equation's coefficients as one matrix (the Taylor part alone here)."""
        return F

    def state_names(self, ys: list[str], us: list[str]) -> list[str]:
        """``x1``, ``x2``, ...: latent states have no names of their own."""
        return [f"x{i + 1}" for i in range(self.n)]

    def feature_names(
        self, states: list[str], us: list[str], ys: list[str]
    ) -> tuple[list[str], list[str]]:
        """The names of ``f``'s and of ``g``'s basis columns (Taylor terms)."""
        zg = states + (us if self.feedthrough else [])
        return (
            self.lib_f.get_feature_names(states + us),
            self.lib_g.get_feature_names(zg[: self.lib_g.n_features_in_]),
        )

    def coefficient_matrices(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``F`` (n, Lf) and ``G`` (p, Lg): the Taylor coefficients of ``f`` and ``g``."""
        return self.unpack(theta)

    # -------------------------------------------------- what pruning may change
    def taylor_blocks(self) -> list[tuple[MonomialLibrary, np.ndarray, np.ndarray]]:
        """The Taylor coefficients ``theta`` starts with: ``(basis, rows, columns)`` of the
        free entries of ``F``, then of ``G``."""
        return [(self.lib_f, self._rf, self._cf), (self.lib_g, self._rg, self._cg)]

    def branch_groups(self) -> list[np.ndarray]:
        """Indices of ``theta`` that remove one branch each when zeroed (none here)."""
        return []

    def with_taylor_zeroed(self, theta: np.ndarray, idx: np.ndarray) -> Any:
        """This structure with the Taylor coefficients ``idx`` (indices of ``theta``) fixed
        at zero: no longer parameters."""
        F, G = self.unpack(theta)
        free_f, free_g = self.free_f.copy(), self.free_g.copy()
        nf = len(self._rf)
        f, g = idx[idx < nf], idx[idx >= nf] - nf
        F[self._rf[f], self._cf[f]], free_f[self._rf[f], self._cf[f]] = 0.0, False
        G[self._rg[g], self._cg[g]], free_g[self._rg[g], self._cg[g]] = 0.0, False
        return dataclasses.replace(self, F0=F, G0=G, free_f=free_f, free_g=free_g)

    def to_dict(self, theta: np.ndarray) -> dict[str, Any]:
        """The bases, the coefficient matrices and their free entries, as JSON values."""
        F, G = self.unpack(theta)
        return {
            "n_states": int(self.n),
            "feedthrough": bool(self.feedthrough),
            "basis_f": write_basis(self.lib_f),
            "basis_g": write_basis(self.lib_g),
            "coef": F.tolist(),
            "free": self.free_f.astype(int).tolist(),
            "coef_output": G.tolist(),
            "free_output": self.free_g.astype(int).tolist(),
        }

    @classmethod
    def from_dict(cls, r: Fields, frame: dict[str, Any]) -> tuple[Any, np.ndarray]:
        """The Taylor state space a file's fields describe (`to_dict`'s inverse)."""
        return StateSpaceStructure.read_base(r, frame)

    @staticmethod
    def read_base(r: Fields, frame: dict[str, Any]) -> tuple[StateSpaceStructure, np.ndarray]:
        """The plain state space of a file's fields, each checked, and its ``theta``."""
        n, m, p = frame["n"], frame["m"], frame["p"]
        if r.integer("n_states", 1, MAX_DIMENSION * MAX_DIMENSION) != n:
            raise r.fail("n_states", f"must equal the {n} state names.")
        lib_f, lib_g = read_basis(r, "basis_f"), read_basis(r, "basis_g")
        if lib_f.n_features_in_ != n + m or lib_g.n_features_in_ not in (n, n + m):
            raise r.fail("basis_f", f"must be over {n + m} variables (basis_g over {n} or so).")
        Lf, Lg = lib_f.n_output_features_, lib_g.n_output_features_
        form = StateSpaceStructure(
            n, m, p, lib_f, lib_g, r.array("coef", (n, Lf)), r.array("coef_output", (p, Lg)),
            read_mask(r, "free", (n, Lf)), read_mask(r, "free_output", (p, Lg)),
            continuous=frame["continuous"], dt=frame["dt"] or 1.0, substeps=frame["substeps"],
            feedthrough=r.flag("feedthrough") and lib_g.n_features_in_ == n + m,
        )  # fmt: skip
        return form, form.pack(form.F0, form.G0)
