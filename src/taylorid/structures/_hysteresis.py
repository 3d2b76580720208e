"""A hysteresis state of Bouc-Wen type beside the Taylor basis: memory that no polynomial has.

A `HystereticStructure` is a `BranchedStructure` whose last state ``z`` is a
hysteresis of the Bouc-Wen type (exponent 1), driven by a learned velocity-like
direction ``v = c . [x, u]``:

    z' = eta = v - beta |v| z - gamma v |z| = v - a z,   a = beta |v| + gamma v sign(z)

in continuous time; in discrete time ``z+ = z + phi(a) eta`` with
``phi(a) = (1 - exp(-a)) / a``, the exact step of that loop over one sample with
the drive held (``phi = 1`` would be Euler's step, which oscillates and diverges
once ``a > 2``: a larger input than the estimation data's, the stress test's). It
enters the other states' equations through their linear ``z`` column
(``x_i+ = F_i phi(x, u) + ... + w_i z``). ``c`` (n + m), ``beta`` and ``gamma``
are parameters with exact derivatives, so the simulation-error fit moves the
hysteresis' drive and loop shape with the coefficients; ``alpha`` of the classical
form is ``c``'s length (the scale of ``z`` is the weights'). The exponent is 1: the
loops of the Bouc-Wen benchmark and of most fitted hysteresis models, the one
exponent at which the loop is linear in ``z`` between sign changes (so the exact step
exists) and the derivatives are bounded. ``z``'s own row of ``F`` holds only the
``z +`` of the update, and no Taylor term of ``z`` is free: the hysteresis is the one
nonlinear effect of ``z``.

`add_hysteresis` appends ``z`` to a fitted structure (`StateSpaceStructure` or
`BranchedStructure`), the model it extends where the weights are zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..basis._library import MonomialLibrary
from ..files._modelfile import Fields
from ..simulation._kernels import hysteresis_loop
from ..simulation._loop import loop_steps
from ._base import builtin
from ._branches import BranchedStructure, read_branches
from ._state_space import StateSpaceStructure

__all__ = [
    "HystereticStructure",
    "add_hysteresis",
    "hysteresis_trajectory",
    "read_hysteresis",
    "with_hysteresis",
]

#: ``theta``'s shape entries (`shape_parameters`) are read clipped to this magnitude.
CLIP = 300.0
#: Below this ``|a|``, ``phi(a)`` and its derivative are their Taylor series (no 0 / 0).
SMALL_A = 1e-4

#: Where a structure starts the loop's shape ``(beta, gamma)``: loading saturates at
#: ``|z| = 1 / (beta + gamma) = 1``, unloading at ``1 / (beta - gamma) = 2``, in ``c``'s units.
START_SHAPE = (0.75, 0.25)


@builtin
@dataclass
class HystereticStructure(BranchedStructure):
    """`BranchedStructure` whose last state is a Bouc-Wen hysteresis (see the module).

    ``theta`` is ``[free F, free G, W, V, b, c (n + m), beta, gamma]``.

    Examples
    --------
    A first-order plant with a hysteresis driven by its input, ``x+ = 0.9 x + 0.1 u + 0.5 z``:

    >>> from taylorid import MonomialLibrary, StateSpaceStructure
    >>> lib = MonomialLibrary((1,)).build(2)  # over [x, u]
    >>> F, G = np.array([[0.9, 0.1]]), np.array([[1.0, 0.0]])
    >>> base = StateSpaceStructure(1, 1, 1, lib, lib, F, G, F != 0, G != 0)
    >>> form, theta = add_hysteresis(base, base.pack(F, G), np.array([0.0, 0.2]), weight=0.5)
    >>> form.n, form.rate(np.array([[0.0, 0.4]]), np.array([[1.0]]), theta).round(4)
    (2, array([[0.3   , 0.5088]]))
    """

    kind: ClassVar[str] = "hysteretic"
    has_hysteresis: ClassVar[bool] = True

    def __post_init__(self) -> None:
        super().__post_init__()
        self._oc = self.n_params
        self._obeta = self._oc + self.n + self.m
        self.n_params = self._obeta + 2

    # ---------------------------------------------------------------- params
    def pack(self, F, G, branches=None, hysteresis=None) -> np.ndarray:  # type: ignore[override]
        """``theta`` from the coefficients, branches and hysteresis ``(c, beta, gamma)``
        (``beta > |gamma|``: a bounded loop, see `shape_parameters`)."""
        c, beta, gamma = hysteresis if hysteresis is not None else (
            np.zeros(self.n + self.m), *START_SHAPE)  # fmt: skip
        shape = shape_parameters(beta, gamma)
        return np.concatenate([super().pack(F, G, branches), np.ravel(c), shape])

    def hysteresis(self, theta: np.ndarray) -> tuple[np.ndarray, float, float]:
        """``c`` (n + m), ``beta``, ``gamma`` from ``theta``."""
        # clipped where a trial step overflows: a huge loop rate, rejected by its error
        p, q = (min(max(float(t), -CLIP), CLIP) for t in theta[self._obeta : self._obeta + 2])
        e = math.exp(p)
        return theta[self._oc : self._obeta], e * math.cosh(q), e * math.sinh(q)

    @property
    def coupling(self) -> np.ndarray:
        """Where ``theta`` holds the coupling ``w``: the free entries of ``F``'s ``z`` column
        (``z`` alone, degree 1) in the other states' rows."""
        powers = self.lib_f.powers_
        col = np.flatnonzero((powers == np.eye(powers.shape[1], dtype=powers.dtype)[self.n - 1])
                             .all(axis=1))[0]  # fmt: skip
        return np.flatnonzero((self._cf == col) & (self._rf < self.n - 1))

    def split(self, theta: np.ndarray) -> tuple[tuple, np.ndarray]:
        (F, W, V, b), G = super().split(theta)
        return (F, W, V, b, self.hysteresis(theta)), G

    # ------------------------------------------------------------- equations
    def eta(self, z: np.ndarray, v: np.ndarray, beta: float, gamma: float, jac: bool) -> tuple:
        """The update of ``z`` at the hysteresis ``z`` and drive ``v`` (B,): ``eta``
        (continuous) or ``phi(a) eta`` (discrete), and with ``jac`` its derivatives in
        ``v``, ``z``, ``beta`` and ``gamma``."""
        sz = np.sign(z)
        a = beta * np.abs(v) + gamma * v * sz
        e = v - a * z
        if self.continuous:
            phi, dphi = 1.0, 0.0
        else:
            phi, dphi = _phi(a)
        if not jac:
            return phi * e, None
        pe = dphi * e  # d(phi eta)/da = phi' eta - phi z
        da_v, da_beta, da_gamma = beta * np.sign(v) + gamma * sz, np.abs(v), v * sz
        d_a = pe - phi * z
        return phi * e, (phi + d_a * da_v, -phi * a, d_a * da_beta, d_a * da_gamma)

    def rate_sensitivity(self, x, u, Fb, S, basis=None):
        """The branched part's rate and sensitivity plus ``eta`` in ``z``'s row."""
        c, beta, gamma = Fb[4]
        v, dv = super().rate_sensitivity(x, u, Fb[:4], S, basis)
        zu = np.hstack([x, u]) if self.m else x
        drive = zu @ c
        e, d = self.eta(x[:, -1], drive, beta, gamma, S is not None)
        v[:, -1] += e
        if S is None:
            return v, None
        d_v, d_z, d_beta, d_gamma = d
        n = self.n
        dv[:, -1] += d_v[:, None] * np.einsum("j,bjq->bq", c[:n], S) + d_z[:, None] * S[:, -1]
        dv[:, -1, self._oc : self._obeta] += d_v[:, None] * zu
        # theta holds (p, q): beta = e^p cosh q, gamma = e^p sinh q (`shape_parameters`)
        dv[:, -1, self._obeta] += d_beta * beta + d_gamma * gamma
        dv[:, -1, self._obeta + 1] += d_beta * gamma + d_gamma * beta
        return v, dv

    def jacobians(self, x, u, theta):
        """The branched part's exact Jacobians plus ``eta``'s in ``z``'s row."""
        fx, fu, gx, gu = super().jacobians(x, u, theta)
        c, beta, gamma = self.hysteresis(theta)
        zu = np.hstack([x, u]) if self.m else x
        d_v, d_z = self.eta(x[:, -1], zu @ c, beta, gamma, True)[1][:2]
        n = self.n
        fx[:, -1] += d_v[:, None] * c[None, :n]
        fx[:, -1, -1] += d_z
        fu[:, -1] += d_v[:, None] * c[None, n:]
        return fx, fu, gx, gu

    def hysteresis_parts(
        self, theta: np.ndarray, names: list[str], precision: int = 4
    ) -> list[tuple[str, str]]:
        """``[("eta", ...), ("a", ...), ("v", ...)]``: the hysteresis' definitions, as text."""
        c, beta, gamma = self.hysteresis(theta)
        z = names[self.n - 1]
        body = " ".join(
            f"{'-' if k < 0 else '+'} {abs(k):.{precision}g} {nm}"
            for k, nm in zip(c, names, strict=True)
            if k
        ).lstrip("+ ")
        g = f"{'-' if gamma < 0 else '+'} {abs(gamma):.{precision}g}"
        eta = f"v - a {z}" if self.continuous else f"(1 - exp(-a)) / a (v - a {z})"
        return [("eta", eta), ("a", f"{beta:.{precision}g} |v| {g} v sign({z})"),
                ("v", body or "0")]  # fmt: skip

    # ------------------------------------------------------------ the contract
    def linear_states(self) -> int:
        """The states beside the hysteresis: the linear model it extends."""
        return self.n - 1

    def kernel_hysteresis(self, F: Any) -> tuple:
        """The kernel's hysteresis arguments: ``(c, beta, gamma)`` and where theta holds them."""
        c, beta, gamma = F[4]
        return (True, np.ascontiguousarray(c, dtype=float), float(beta), float(gamma),
                int(self._oc), int(self._obeta))  # fmt: skip

    def stacked_rows(self, F: Any) -> np.ndarray:
        """``[F W e]``: the Taylor coefficients, the branches' weights, and ``eta``'s unit
        column in ``z``'s row."""
        return np.hstack([F[0], F[1], np.eye(len(F[0]))[:, -1:]])

    def to_dict(self, theta: np.ndarray) -> dict[str, Any]:
        """The Taylor state space, its branches (if any) and the hysteresis: ``c``, the
        loop's shape as theta holds it (``shape``: every value the fit can reach reads
        back, the limits where ``beta`` and ``gamma`` vanish or ``cosh q = sinh q`` in
        floating point included) and ``beta``, ``gamma`` for the reader's eye."""
        d = StateSpaceStructure.to_dict(self, theta)
        if self.kinds:
            d["branches"] = self.branches_json(theta)
        c, beta, gamma = self.hysteresis(theta)
        shape = theta[self._obeta : self._obeta + 2]
        d["hysteresis"] = {"c": c.tolist(), "shape": shape.tolist(), "beta": beta, "gamma": gamma}
        return d

    @classmethod
    def from_dict(cls, r: Fields, frame: dict[str, Any]) -> tuple[Any, np.ndarray]:
        form, theta = StateSpaceStructure.read_base(r, frame)
        if r.has("branches"):
            form, theta = read_branches(r, form, theta)
        return read_hysteresis(r, form, theta)

    def hysteresis_label(self, theta: np.ndarray, names: list[str], precision: int = 4) -> str:
        """``eta = v - a z, a = 0.5 |v| + 0.3 v sign(z), v = 0.2 x2 + 0.1 u~``, as text."""
        return ", ".join(f"{k} = {v}" for k, v in self.hysteresis_parts(theta, names, precision))


def shape_parameters(beta: float, gamma: float) -> np.ndarray:
    """``(p, q)`` with ``beta = e^p cosh q``, ``gamma = e^p sinh q``: the loop's shape as
    ``theta`` holds it, so that every ``theta`` is a bounded loop (``beta > |gamma|``:
    ``beta + gamma = e^(p + q)`` and ``beta - gamma = e^(p - q)``, the inverse loading and
    unloading saturation levels, both positive) and the optimiser needs no constraint.
    A loop with ``beta + gamma <= 0`` grows without bound while the drive keeps its sign
    (exponentially in ``z``): fitted to one record, it diverged on the next."""
    if not (math.isfinite(beta) and math.isfinite(gamma) and beta > abs(gamma)):
        raise ValueError(f"a bounded loop needs beta > |gamma|; got beta={beta}, gamma={gamma}.")
    return np.array([0.5 * math.log((beta + gamma) * (beta - gamma)),
                     0.5 * math.log((beta + gamma) / (beta - gamma))])  # fmt: skip


def _phi(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``phi(a) = (1 - exp(-a)) / a`` and its derivative, by series near 0."""
    a = np.asarray(a, dtype=float)
    small = np.abs(a) < SMALL_A
    safe = np.where(small, 1.0, a)
    with np.errstate(over="ignore", invalid="ignore"):
        em = np.exp(-np.minimum(safe, 700.0))
        phi = np.where(small, 1.0 - a / 2.0 + a * a / 6.0, -np.expm1(-safe) / safe)
        dphi = np.where(small, -0.5 + a / 3.0 - a * a / 8.0, (em * (1.0 + safe) - 1.0) / safe**2)
    return phi, dphi


def _widen(lib: MonomialLibrary, at: int) -> tuple[MonomialLibrary, np.ndarray, np.ndarray]:
    """``lib`` over one more variable, inserted at ``at``; where each old column went, and
    the new library's columns of that variable alone (degree 1)."""
    wide = MonomialLibrary(lib.degrees, lib.include_bias).build(lib.n_features_in_ + 1)
    index = {tuple(p): i for i, p in enumerate(wide.powers_)}
    old = np.insert(lib.powers_, at, 0, axis=1)
    where = np.array([index[tuple(p)] for p in old], dtype=int)
    unit = np.zeros(wide.powers_.shape[1], dtype=wide.powers_.dtype)
    unit[at] = 1
    return wide, where, np.array([index[tuple(unit)]])


def add_hysteresis(
    form: StateSpaceStructure,
    theta: np.ndarray,
    direction: np.ndarray,
    weight: float = 0.0,
    beta: float = START_SHAPE[0],
    gamma: float = START_SHAPE[1],
) -> tuple[HystereticStructure, np.ndarray]:
    """``form`` with a hysteresis state ``z`` appended, driven along ``direction`` (n + m over
    ``form``'s states and inputs), coupled into every state by ``weight``; and theta.

    Every coefficient of ``form`` keeps its value (and its being free): with
    ``weight = 0`` the new structure's outputs are ``form``'s.
    """
    if form.lib_f.terms_ or form.lib_g.terms_:
        raise ValueError("a hysteresis state needs bases of monomials only (no extra terms).")
    n, m, p = form.n, form.m, form.p
    lib_f, where_f, zcol = _widen(form.lib_f, n)
    lib_g, where_g, _ = _widen(form.lib_g, n)
    F_old, G_old = form.unpack(theta)
    F = np.zeros((n + 1, lib_f.n_output_features_))
    free_f = np.zeros(F.shape, dtype=bool)
    F[:n, where_f], free_f[:n, where_f] = F_old, form.free_f
    F[:n, zcol], free_f[:n, zcol] = weight, True  # the coupling w z
    if not form.continuous:
        F[n, zcol] = 1.0  # z+ = z + eta
    G = np.zeros((p, lib_g.n_output_features_))
    free_g = np.zeros(G.shape, dtype=bool)
    G[:, where_g], free_g[:, where_g] = G_old, form.free_g
    wide = StateSpaceStructure(
        n + 1, m, p, lib_f, lib_g, F, G, free_f, free_g,
        continuous=form.continuous, dt=form.dt, substeps=form.substeps,
        feedthrough=form.feedthrough,
    )  # fmt: skip
    kinds, branches = form.branch_kinds, None
    if kinds:  # no weight on z's row, no direction along z
        W, V, b = form.branches(theta)
        branches = (np.vstack([W, np.zeros((1, len(kinds)))]), np.insert(V, n, 0.0, axis=0), b)
    c = np.insert(np.asarray(direction, float), n, 0.0)
    return with_hysteresis(wide, wide.pack(F, G), c, beta, gamma, kinds=kinds, branches=branches)


def with_hysteresis(
    form: StateSpaceStructure,
    theta: np.ndarray,
    c: np.ndarray,
    beta: float,
    gamma: float,
    kinds: tuple[str, ...] = (),
    branches: tuple | None = None,
    shape: np.ndarray | None = None,
) -> tuple[HystereticStructure, np.ndarray]:
    """``form`` read as a `HystereticStructure`: its last state is the hysteresis (as a
    model file holds it), driven along ``c`` (n + m), with branches of ``kinds``.
    ``shape`` (the loop's ``(p, q)`` as theta holds them), where given, is taken as it is
    instead of ``beta`` and ``gamma``: the exact parameters, every value reachable."""
    out = HystereticStructure(
        form.n, form.m, form.p, form.lib_f, form.lib_g, form.F0, form.G0, form.free_f,
        form.free_g, continuous=form.continuous, dt=form.dt, substeps=form.substeps,
        feedthrough=form.feedthrough, kinds=tuple(kinds),
    )  # fmt: skip
    F, G = form.unpack(theta)
    if shape is None:
        return out, out.pack(F, G, branches, (np.asarray(c, float), beta, gamma))
    theta = out.pack(F, G, branches)
    theta[out._oc : out._obeta] = np.asarray(c, float)
    theta[out._obeta : out._obeta + 2] = shape
    return out, theta


def read_hysteresis(r: Fields, form: Any, theta: np.ndarray) -> tuple[Any, np.ndarray]:
    """``form`` (a state space, branched or not) with the file's ``hysteresis`` as its last
    state, every field checked.

    A file holds the loop's shape as theta does (``shape``, finite numbers): any value
    reads back. Files written before it hold ``beta`` and ``gamma`` alone, which must make
    a bounded loop (``beta > |gamma|``)."""
    sub = r.sub("hysteresis")
    n, m = form.n, form.m
    if n < 2:
        raise r.fail("hysteresis", "needs at least one state beside the hysteresis (the last).")
    c = sub.array("c", (n + m,))
    kinds = form.branch_kinds
    branches = form.branches(theta) if kinds else None
    if sub.has("shape"):
        shape = sub.array("shape", (2,))
        out, theta = with_hysteresis(form, theta, c, 0.0, 0.0, kinds, branches, shape=shape)
        _, beta, gamma = out.hysteresis(theta)
        for key, value in (("beta", beta), ("gamma", gamma)):  # the reader's copies agree
            if key in sub.m and not math.isclose(sub.number(key), value, rel_tol=1e-12):
                raise sub.fail(
                    key, f"is {sub.number(key):g}, but the loop's shape gives {value:g}."
                )
        return out, theta
    beta, gamma = sub.number("beta"), sub.number("gamma")
    if not beta > abs(gamma):
        raise sub.fail("beta", f"must exceed |gamma| = {abs(gamma):g} (a bounded loop).")
    return with_hysteresis(form, theta, c, beta, gamma, kinds, branches)


def hysteresis_trajectory(
    form: HystereticStructure, theta: np.ndarray, X: np.ndarray, U: np.ndarray
) -> np.ndarray:
    """``z`` along a record whose other states are ``X`` (K, n - 1), from ``z = 0``: where
    the fit's windows start it (the recursion forgets its start within a swing)."""
    c, beta, gamma = form.hysteresis(theta)
    n = form.n
    drive = X @ c[: n - 1] + (U @ c[n:] if form.m else 0.0)
    return loop(drive, beta, gamma, form.continuous, form.dt)


def loop(drive: np.ndarray, beta: float, gamma: float, continuous: bool, dt: float = 1.0):
    """The hysteresis ``z`` (K,) a drive ``v`` (K,) gives from ``z = 0``: the exact step of
    the loop per sample (discrete time) or Euler's over ``dt`` (continuous).

    Scalar arithmetic, as fast as a NumPy loop is slow for one trajectory: the fit's
    start runs a grid of them, compiled where Numba is (`hysteresis_loop`).
    """
    out = hysteresis_loop(drive, beta, gamma, continuous, dt, SMALL_A)
    if out is not None:
        return out
    out = np.empty(len(drive))
    loop_steps(np.asarray(drive, dtype=float).tolist(), beta, gamma, continuous, dt, SMALL_A, out)
    return out
