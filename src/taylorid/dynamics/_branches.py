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
a dead zone's kink; ``abs_times`` is quadratic drag. The branches act in the state
equation: an output map through them would feed the input through to the output
where the model has no feedthrough, and a latent state can carry a saturated
output.

The kinds are the term registry's (`taylorid.basis._terms`) with scale 1, those
that have a nonzero derivative (a ``sign`` branch could never learn its direction).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..basis._terms import get_term_kind
from ._structures import StateSpaceStructure

__all__ = ["BRANCH_KINDS", "BranchedStructure", "add_branches", "check_branch_kinds"]

#: Kinds a branch may be: registered, with a derivative that is not zero everywhere, and with
#: a Python and a C form for `equations`.
BRANCH_KINDS = ("tanh", "abs", "abs_times", "sin", "cos")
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


@dataclass
class BranchedStructure(StateSpaceStructure):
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

    def __post_init__(self) -> None:
        super().__post_init__()
        n, m, r = self.n, self.m, len(self.kinds)
        self.r = r
        self._oW = self.n_params
        self._oV = self._oW + n * r
        self._ob = self._oV + (n + m) * r
        self.n_params = self._ob + r
        self._fns = [get_term_kind(k) for k in self.kinds]

    # ---------------------------------------------------------------- params
    def pack(self, F: np.ndarray, G: np.ndarray, branches: tuple | None = None) -> np.ndarray:
        W, V, b = branches if branches is not None else self.zero_branches()
        base = super().pack(F, G)
        return np.concatenate([base, np.ravel(W), np.ravel(V), np.ravel(b)])

    def zero_branches(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n, m, r = self.n, self.m, self.r
        return np.zeros((n, r)), np.zeros((n + m, r)), np.zeros(r)

    def branches(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``W`` (n, r), ``V`` (n + m, r), ``b`` (r) from ``theta``."""
        n, m, r = self.n, self.m, self.r
        W = theta[self._oW : self._oV].reshape(n, r)
        V = theta[self._oV : self._ob].reshape(n + m, r)
        return W, V, theta[self._ob : self._ob + r]

    def split(self, theta: np.ndarray) -> tuple[tuple, np.ndarray]:
        F, G = self.unpack(theta)
        return (F, *self.branches(theta)), G

    # ------------------------------------------------------------- equations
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

    def rate_sensitivity(self, x, u, Fb, S, basis=None):
        """The Taylor part's rate and sensitivity (`StateSpaceStructure`) plus the branches'."""
        F, W, V, b = Fb
        v, dv = super().rate_sensitivity(x, u, F, S, basis)
        if not self.r:  # no branches (a `HystereticStructure` may have none)
            return v, dv
        z = np.hstack([x, u]) if self.m else x
        h, dh = self.activations(z @ V + b, S is not None)
        v = v + h @ W.T
        if S is None:
            return v, None
        n, r, B = self.n, self.r, len(x)
        Wd = W[None] * dh[:, None, :]  # (B, n, r): d(W h)_i / d a_k
        dv += (Wd @ V[:n].T) @ S
        rows = np.arange(n)[:, None]
        dv[:, rows, self._oW + rows * r + np.arange(r)] += h[:, None, :]
        dv[:, :, self._oV : self._ob] += (Wd[:, :, None, :] * z[:, None, :, None]).reshape(B, n, -1)
        dv[:, :, self._ob : self._ob + r] += Wd
        return v, dv

    def jacobians(
        self, x: np.ndarray, u: np.ndarray, theta: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The Taylor part's exact Jacobians plus the branches' ``W diag(h') V'``."""
        fx, fu, gx, gu = super().jacobians(x, u, theta)
        W, V, b = self.branches(theta)
        z = np.hstack([x, u]) if self.m else x
        Wd = W[None] * self.activations(z @ V + b, True)[1][:, None, :]
        n = self.n
        return fx + Wd @ V[:n].T, fu + Wd @ V[n:].T, gx, gu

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


def add_branches(
    form: StateSpaceStructure,
    theta: np.ndarray,
    kinds: tuple[str, ...],
    V: np.ndarray,
    W: np.ndarray | None = None,
    b: np.ndarray | None = None,
) -> tuple[BranchedStructure, np.ndarray]:
    """``form`` with branches of ``kinds`` along the columns of ``V`` (n + m, r), and theta.

    ``theta`` holds ``form``'s coefficients; the weights ``W`` default to
    `START_WEIGHT` and the offsets ``b`` to zero: the model it extends, to that
    relative size (where a fit starts). A model file gives all three.
    """
    out = BranchedStructure(
        form.n,
        form.m,
        form.p,
        form.lib_f,
        form.lib_g,
        form.F0,
        form.G0,
        form.free_f,
        form.free_g,
        continuous=form.continuous,
        dt=form.dt,
        substeps=form.substeps,
        feedthrough=form.feedthrough,
        kinds=tuple(kinds),
    )
    F, G = form.unpack(theta)
    r = len(kinds)
    W = np.full((form.n, r), START_WEIGHT) if W is None else W
    b = np.zeros(r) if b is None else b
    return out, out.pack(F, G, (W, np.asarray(V, float), b))
