"""Branches on learned directions: friction, saturation and dead zones beside the Taylor basis.

A `BranchedStructure` is a `StateSpaceStructure` whose state equation has, beside
the Taylor polynomial, ``r`` univariate branches of learned directions (the
decoupled form of decoupled PNLSS, Dreesen et al. 2018):

    x+ (or x') = F phi(x, u) + W h,   h_k = kind_k(v_k . [x, u] + b_k)

``W`` (n, r), ``V = [v_1 .. v_r]`` (n + m, r) and ``b`` (r) are parameters like
``F`` and ``G``, with exact derivatives, so the simulation-error fit moves the
directions and the offsets with the coefficients. ``tanh`` on a velocity-like
direction is friction, Coulomb's smoothed with a fitted width (the direction's
length is ``1 / epsilon``), and two of them on one direction with different widths
give a Stribeck bump; ``tanh`` on a level is a saturation; ``abs`` with an offset is
a dead zone's kink; ``abs_times`` is quadratic drag; ``softplus`` with an offset is a
hard saturation's hinge (with a weight that cancels the slope beyond it, a clip at a
learned level whose sharpness is the direction's length: an overflow). The branches act in the state
equation: an output map through them would feed the input through to the output
where the model has no feedthrough, and a latent state can carry a saturated
output.

`BranchedLaggedStructure` puts the same branches in the lagged form's output
equation, over its regressors: ``y[k] = Theta phi(z) + W h(V' z + b)``; a ``tanh``
along ``y[k-1] - y[k-2]`` is friction on the velocity a position record holds.

The kinds are the term registry's (`taylorid.basis._terms`) with scale 1, those
that have a nonzero derivative (a ``sign`` branch could never learn its direction).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..basis._terms import builtin_term_kind
from ..files._modelfile import MAX_DIMENSION, Fields
from ..simulation._kernels import COMPILED_KINDS
from ._base import builtin
from ._lagged import LaggedStructure
from ._state_space import StateSpaceStructure

__all__ = [
    "BRANCH_KINDS",
    "BranchedLaggedStructure",
    "BranchedStructure",
    "add_branches",
    "branch_shape",
    "check_branch_kinds",
    "read_branches",
]

#: Kinds a branch may be: registered, with a derivative that is not zero everywhere, and with
#: a Python and a C form for `equations`.
BRANCH_KINDS = ("tanh", "abs", "abs_times", "sin", "cos", "softplus")
#: The branches' weights start this small: the model starts as the one it extends (to this
#: relative size) and every parameter has a gradient from the first step. A fit starts
#: from smaller ones where this size already moves the held-out error
#: (`taylorid.latent._select`: a plant with an integrator drifts on the smallest offset).
START_WEIGHT = 1e-3


def check_branch_kinds(kinds: Any) -> tuple[str, ...]:
    """``kinds`` as a tuple of branch kinds; a `ValueError` naming a bad one."""
    if isinstance(kinds, str):
        kinds = (kinds,)
    out = tuple(kinds)
    for k in out:
        if k not in BRANCH_KINDS:
            hint = " (a sign has no derivative: use 'tanh', a smooth sign)" if k == "sign" else ""
            known = ", ".join(BRANCH_KINDS)
            raise ValueError(f"A branch kind must be one of {known}; got {k!r}{hint}.")
    return out


class _BranchTerms:
    """What branches are on any structure: ``W`` (rows, r), ``V`` (over, r) and ``b`` (r)
    after the structure's own parameters, and their values and sensitivities.

    ``rows`` are the equations the branches enter (the states; a lagged form's outputs),
    ``over`` the variables their directions weigh (``[x, u]``; the lagged regressors).
    """

    kinds: tuple[str, ...]
    n_params: int

    def _init_branches(self, rows: int, over: int) -> None:
        r = len(self.kinds)
        self.r, self._branch_shape = r, (rows, over)
        self._oW = self.n_params
        self._oV = self._oW + rows * r
        self._ob = self._oV + over * r
        self.n_params = self._ob + r
        self._fns = [builtin_term_kind(k) for k in self.kinds]  # as the kernels compute them

    def zero_branches(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        (rows, over), r = self._branch_shape, self.r
        return np.zeros((rows, r)), np.zeros((over, r)), np.zeros(r)

    def branches(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``W`` (rows, r), ``V`` (over, r), ``b`` (r) from ``theta``."""
        (rows, over), r = self._branch_shape, self.r
        W = theta[self._oW : self._oV].reshape(rows, r)
        V = theta[self._oV : self._ob].reshape(over, r)
        return W, V, theta[self._ob : self._ob + r]

    def activations(self, a: np.ndarray, jac: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """Each branch's value at its argument ``a`` (B, r), and its derivative."""
        if all(k == "tanh" for k in self.kinds):
            h = np.tanh(a)
            return h, (1.0 - h * h if jac else None)
        h, dh = np.empty_like(a), np.empty_like(a) if jac else None
        for k, fn in enumerate(self._fns):
            h[:, k] = fn.value(a[:, k], 1.0)
            if jac:
                dh[:, k] = fn.derivative(a[:, k], 1.0)
        return h, dh

    def _add_branches(self, z, Vx, branches, v, dv, S):
        """``v + W h(z V + b)`` and its sensitivity ``dv`` (B, rows, P) given the state's
        ``S``; ``Vx`` are the rows of ``V`` that weigh the state (``dz/dx`` selects them)."""
        W, V, b = branches
        h, dh = self.activations(z @ V + b, S is not None)
        v = v + h @ W.T
        if S is None:
            return v, None
        (rows, _), r, B = self._branch_shape, self.r, len(z)
        Wd = W[None] * dh[:, None, :]  # (B, rows, r): d(W h)_i / d a_k
        dv += (Wd @ Vx.T) @ S
        at = np.arange(rows)[:, None]
        dv[:, at, self._oW + at * r + np.arange(r)] += h[:, None, :]
        dv[:, :, self._oV : self._ob] += (Wd[:, :, None, :] * z[:, None, :, None]).reshape(
            B, rows, -1
        )
        dv[:, :, self._ob : self._ob + r] += Wd
        return v, dv

    @property
    def branch_kinds(self) -> tuple[str, ...]:
        """The kinds of the branches, in order."""
        return tuple(self.kinds)

    def stacked_rows(self, Fb: Any) -> np.ndarray:
        """``[F W]``: the Taylor coefficients, then the branches' weights."""
        return np.hstack([Fb[0], Fb[1]])

    def to_dict(self, theta: np.ndarray) -> dict[str, Any]:
        """The structure these branches extend, as it writes itself, and the branches."""
        return {**super().to_dict(theta), "branches": self.branches_json(theta)}  # type: ignore[misc]

    def branches_json(self, theta: np.ndarray) -> dict[str, Any]:
        """The branches as JSON values: kinds, ``W``, ``V``, ``b``."""
        W, V, b = self.branches(theta)
        return {"kinds": list(self.kinds), "W": W.tolist(), "V": V.tolist(), "b": b.tolist()}

    def branch_groups(self) -> list[np.ndarray]:
        """Indices of ``theta`` that remove one branch each when zeroed: its weights ``W[:, k]``."""
        rows, r = self._branch_shape[0], self.r
        return [self._oW + np.arange(rows) * r + k for k in range(r)]

    def without_branches(self, theta: np.ndarray, dropped: list[int]) -> tuple[Any, np.ndarray]:
        """This structure without the branches ``dropped``, and its ``theta``: the other
        branches' weights, directions and offsets as they were, and what follows them (a
        hysteresis' parameters) copied bit for bit. With no branch left, the structure
        these branches extend (`plain`), unless something follows them."""
        kept = [k for k in range(self.r) if k not in dropped]
        W, V, b = self.branches(theta)
        tail = theta[self._ob + self.r :]
        head = theta[: self._oW]
        if not kept and not tail.size:
            return self.plain(), head
        out = dataclasses.replace(self, kinds=tuple(self.kinds[k] for k in kept))
        rest = [np.ravel(W[:, kept]), np.ravel(V[:, kept]), b[kept], tail]
        return out, np.concatenate([head, *rest])

    def _kernel_branch_tuple(self, Fb: Any) -> tuple[np.ndarray, tuple]:
        """The coefficient matrix and the kernels' branch tuple ``(W, V, b, offsets)``."""
        M, Wb, Vb, bb = (np.ascontiguousarray(a, dtype=float) for a in Fb[:4])
        kinds = np.array([COMPILED_KINDS.index(k) for k in self.kinds], dtype=np.int64)
        return M, (Wb, Vb, bb, int(self._oW), int(self._oV), int(self._ob), kinds)

    def _branch_slopes(self, z: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """``W diag(h') `` at ``z`` (B, rows, r): times ``V'`` the branches' Jacobian."""
        W, V, b = self.branches(theta)
        return W[None] * self.activations(z @ V + b, True)[1][:, None, :]

    def branch_labels(self, theta: np.ndarray, names: list[str], precision: int = 4) -> list[str]:
        """``h1 = tanh(0.5 x1 - 0.2 u~ + 0.1)``: each branch's definition, as text."""
        _, V, b = self.branches(theta)
        out = []
        for k, kind in enumerate(self.kinds):
            terms = [(V[j, k], nm) for j, nm in enumerate(names)] + [(b[k], "1")]
            body = " ".join(
                f"{'-' if c < 0 else '+'} {abs(c):.{precision}g}" + ("" if nm == "1" else f" {nm}")
                for c, nm in terms
                if c != 0
            ).lstrip("+ ")
            out.append(f"h{k + 1} = {kind}({body or '0'})")
        return out


@builtin
@dataclass
class BranchedStructure(_BranchTerms, StateSpaceStructure):
    """``x+ = F phi([x, u]) + W h(V'[x, u] + b)``; ``y = G psi([x, u])`` (see the module).

    ``theta`` is ``[free F, free G, W (row-major), V (row-major), b]``; `add_branches`
    builds one from a `StateSpaceStructure`.

    Examples
    --------
    A first-order map with a saturating branch along the state:
    ``x+ = 0.9 x + 0.1 u - 0.2 tanh(5 x)``.

    >>> from taylorid import MonomialLibrary, StateSpaceStructure
    >>> lib = MonomialLibrary((1,)).build(2)  # over [x, u]
    >>> F, G = np.array([[0.9, 0.1]]), np.array([[1.0, 0.0]])
    >>> base = StateSpaceStructure(1, 1, 1, lib, lib, F, G, F != 0, G != 0)
    >>> form, theta = add_branches(base, base.pack(F, G), ("tanh",), np.array([[5.0], [0.0]]),
    ...                            W=np.array([[-0.2]]))
    >>> form.rate(np.array([[0.1]]), np.array([[0.0]]), theta).round(4)
    array([[-0.0024]])
    >>> form.n_params  # 2 of F, 1 of G, then W, V (2) and b
    7
    """

    kinds: tuple[str, ...] = ()

    kind: ClassVar[str] = "branched"

    def __post_init__(self) -> None:
        super().__post_init__()
        self._init_branches(self.n, self.n + self.m)

    def kernel_branches(self, F: Any) -> tuple[np.ndarray, tuple]:
        return self._kernel_branch_tuple(F)

    def plain(self) -> StateSpaceStructure:
        """The Taylor state space these branches extend."""
        return StateSpaceStructure(
            self.n, self.m, self.p, self.lib_f, self.lib_g, self.F0, self.G0, self.free_f,
            self.free_g, continuous=self.continuous, dt=self.dt, substeps=self.substeps,
            feedthrough=self.feedthrough,
        )  # fmt: skip

    @classmethod
    def from_dict(cls, r: Fields, frame: dict[str, Any]) -> tuple[Any, np.ndarray]:
        return read_branches(r, *StateSpaceStructure.read_base(r, frame))

    # ---------------------------------------------------------------- params
    def pack(self, F: np.ndarray, G: np.ndarray, branches: tuple | None = None) -> np.ndarray:
        W, V, b = branches if branches is not None else self.zero_branches()
        base = super().pack(F, G)
        return np.concatenate([base, np.ravel(W), np.ravel(V), np.ravel(b)])

    def split(self, theta: np.ndarray) -> tuple[tuple, np.ndarray]:
        F, G = self.unpack(theta)
        return (F, *self.branches(theta)), G

    # ------------------------------------------------------------- equations
    def rate_sensitivity(self, x, u, Fb, S, basis=None):
        """The Taylor part's rate and sensitivity (`StateSpaceStructure`) plus the branches'."""
        F, *branches = Fb
        v, dv = super().rate_sensitivity(x, u, F, S, basis)
        if not self.r:  # no branches (a `HystereticStructure` may have none)
            return v, dv
        z = np.hstack([x, u]) if self.m else x
        return self._add_branches(z, branches[1][: self.n], branches, v, dv, S)

    def jacobians(
        self, x: np.ndarray, u: np.ndarray, theta: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The Taylor part's exact Jacobians plus the branches' ``W diag(h') V'``."""
        fx, fu, gx, gu = super().jacobians(x, u, theta)
        V, n = self.branches(theta)[1], self.n
        Wd = self._branch_slopes(np.hstack([x, u]) if self.m else x, theta)
        return fx + Wd @ V[:n].T, fu + Wd @ V[n:].T, gx, gu


@builtin
@dataclass
class BranchedLaggedStructure(_BranchTerms, LaggedStructure):
    """The lagged form with branches: ``y[k] = Theta phi(z) + W h(V' z + b)``, ``z`` its
    regressors (`LaggedStructure.regressors`).

    ``theta`` is ``[free Theta, W (p, r), V (nz, r), b]``. A ``tanh`` along the output's
    difference ``y[k-1] - y[k-2]`` is friction on the velocity a lagged form measures.

    Examples
    --------
    ``y[k] = 0.9 y[k-1] + 0.1 u[k-1] - 0.05 tanh(20 (y[k-1] - y[k-2]))``:

    >>> from taylorid import MonomialLibrary
    >>> from taylorid.dynamics import LaggedStructure
    >>> lib = MonomialLibrary((1,)).build(3)  # over [y[k-1], y[k-2], u[k-1]]
    >>> Theta = np.array([[0.9, 0.0, 0.1]])
    >>> base = LaggedStructure(2, 1, 1, 1, lib, Theta, Theta != 0, feedthrough=False)
    >>> form, theta = add_branches(base, base.pack(Theta), ("tanh",),
    ...                            np.array([[20.0], [-20.0], [0.0]]), W=-0.05)
    >>> window = np.array([[0.1, 0.0, 0.0]])  # y[k-1], y[k-2], u[k-1]
    >>> form.output(window, np.zeros((1, 1)), theta).round(4)
    array([[0.0418]])
    """

    kinds: tuple[str, ...] = ()

    kind: ClassVar[str] = "branched-lagged"

    def __post_init__(self) -> None:
        super().__post_init__()
        self._init_branches(self.p, self.lib.n_features_in_)

    def kernel_branches(self, Theta: Any, over: int) -> tuple[np.ndarray, tuple]:
        return self._kernel_branch_tuple(Theta)

    def plain(self) -> LaggedStructure:
        """The lagged form these branches extend."""
        return LaggedStructure(self.na, self.nb, self.m, self.p, self.lib, self.Theta0, self.free,
                               self.feedthrough)  # fmt: skip

    @classmethod
    def from_dict(cls, r: Fields, frame: dict[str, Any]) -> tuple[Any, np.ndarray]:
        return read_branches(r, *LaggedStructure.read_base(r, frame))

    def pack(self, Theta: np.ndarray, branches: tuple | None = None) -> np.ndarray:
        W, V, b = branches if branches is not None else self.zero_branches()
        return np.concatenate([super().pack(Theta), np.ravel(W), np.ravel(V), np.ravel(b)])

    def split(self, theta: np.ndarray) -> tuple[tuple, tuple]:
        Fb = (self.unpack(theta), *self.branches(theta))
        return Fb, Fb

    def _state_rows(self, V: np.ndarray) -> np.ndarray:
        """The rows of ``V`` (over the regressors) that weigh the lag window's entries."""
        ny = self.na * self.p
        shift = self.m if (self.feedthrough and self.m and self.nb) else 0
        return np.vstack([V[:ny], V[ny + shift :]])

    def evaluate(self, x, S, u, Fb, _Fb=None):
        """`LaggedStructure.evaluate` plus the branches in ``y[k]`` and its sensitivities."""
        Theta, *branches = Fb
        y, dy, xn, Sn = super().evaluate(x, S, u, Theta)
        if not self.r:
            return y, dy, xn, Sn
        z = self.regressors(x, u)
        y, dy = self._add_branches(z, self._state_rows(branches[1]), branches, y, dy, S)
        xn[:, : self.p] = y
        if dy is not None:
            Sn[:, : self.p] = dy
        return y, dy, xn, Sn

    def jacobians(
        self, x: np.ndarray, u: np.ndarray, theta: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """`LaggedStructure.jacobians` plus the branches' ``W diag(h') V'`` in ``y[k]``."""
        fx, fu, gx, gu = super().jacobians(x, u, theta)
        V, p = self.branches(theta)[1], self.p
        Wd = self._branch_slopes(self.regressors(x, u), theta)
        gx = gx + Wd @ self._state_rows(V).T
        ny = self.na * p
        if self.feedthrough and self.m and self.nb:
            gu = gu + Wd @ V[ny : ny + self.m].T
        fx[:, :p], fu[:, :p] = gx, gu
        return fx, fu, gx, gu


def add_branches(
    form: StateSpaceStructure | LaggedStructure,
    theta: np.ndarray,
    kinds: tuple[str, ...],
    V: np.ndarray,
    W: np.ndarray | float | None = None,
    b: np.ndarray | None = None,
) -> tuple[BranchedStructure | BranchedLaggedStructure, np.ndarray]:
    """``form`` with branches of ``kinds`` along the columns of ``V``, and theta.

    ``V`` is (n + m, r) over ``[x, u]`` for a state-space ``form``, (nz, r) over the
    regressors for a lagged one. ``theta`` holds ``form``'s coefficients; the weights
    ``W`` (a matrix, or one number for all) default to `START_WEIGHT` and the offsets
    ``b`` to zero: the model it extends, to that relative size (where a fit starts). A
    model file gives all three.
    """
    if form.kind not in _BRANCHED:
        raise ValueError(
            f"A {form.kind} structure takes no branches (only {', '.join(_BRANCHED)})."
        )
    r = len(kinds)
    if W is None or np.ndim(W) == 0:
        W = np.full((branch_shape(form)[0], r), START_WEIGHT if W is None else float(W))
    b = np.zeros(r) if b is None else b
    return _BRANCHED[form.kind](form, theta, tuple(kinds), (W, np.asarray(V, float), b))


def _branched_state_space(form: Any, theta: np.ndarray, kinds: tuple, branches: tuple) -> tuple:
    out = BranchedStructure(
        form.n, form.m, form.p, form.lib_f, form.lib_g, form.F0, form.G0, form.free_f,
        form.free_g, continuous=form.continuous, dt=form.dt, substeps=form.substeps,
        feedthrough=form.feedthrough, kinds=kinds,
    )  # fmt: skip
    F, G = form.unpack(theta)
    return out, out.pack(F, G, branches)


def _branched_lagged(form: Any, theta: np.ndarray, kinds: tuple, branches: tuple) -> tuple:
    out = BranchedLaggedStructure(form.na, form.nb, form.m, form.p, form.lib, form.Theta0,
                                  form.free, form.feedthrough, kinds=kinds)  # fmt: skip
    return out, out.pack(form.unpack(theta), branches)


#: The plain structures that take branches, by kind, and how.
_BRANCHED = {
    StateSpaceStructure.kind: _branched_state_space,
    LaggedStructure.kind: _branched_lagged,
}


def branch_shape(form: StateSpaceStructure | LaggedStructure) -> tuple[int, int]:
    """Branches on ``form``: how many equations they enter (rows of ``W``) and how many
    variables their directions weigh (rows of ``V``): the states and ``[x, u]``, or a
    lagged form's outputs and regressors."""
    return form.branch_shape()


def read_branches(r: Fields, form: Any, theta: np.ndarray) -> tuple[Any, np.ndarray]:
    """``form`` and ``theta`` with the file's ``branches``, every field checked: kinds among
    `BRANCH_KINDS`, ``W``, ``V``, ``b`` of their shapes."""
    sub = r.sub("branches")
    kinds = sub.get("kinds")
    if not isinstance(kinds, list) or not 1 <= len(kinds) <= MAX_DIMENSION:
        raise sub.fail("kinds", f"must be a list of 1 to {MAX_DIMENSION} branch kinds.")
    for i, k in enumerate(kinds):
        if not isinstance(k, str) or k not in BRANCH_KINDS:
            raise sub.fail(f"kinds[{i}]", f"must be one of {', '.join(BRANCH_KINDS)}.")
    (rows, over), k = branch_shape(form), len(kinds)
    W, V, b = sub.array("W", (rows, k)), sub.array("V", (over, k)), sub.array("b", (k,))
    return add_branches(form, theta, tuple(kinds), V, W, b)
