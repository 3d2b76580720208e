"""Named extra terms beside the Taylor monomials, and the one registry of their kinds.

A term kind is a function of one variable ``v`` and a positive scale ``s`` with its
exact derivative. Registering it (`register_term_kind`) is all a new kind needs:
`Term` accepts it, the basis evaluates it and its Jacobian (exactly, so
simulation-error fits get exact gradients through it), both estimators take it as an
extra term, and the model files save and read it by name. Nothing is ever read
back as code: a file names a registered kind, never a function.

The paper's friction structure is here: ``sign`` (Coulomb), ``tanh`` (a smooth
sign, ``tanh(v/s)``), ``abs``, ``abs_times`` (``v|v|``, quadratic drag) and the
periodic ``sin``/``cos`` (a pendulum's gravity).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import DataError

__all__ = ["Term", "TermKind", "get_term_kind", "list_term_kinds", "register_term_kind"]

Fn = Callable[[np.ndarray, float], np.ndarray]


@dataclass(frozen=True)
class TermKind:
    """A registered kind: value ``value(v, s)``, derivative ``derivative(v, s)`` and a label.

    ``scaled`` says whether the scale enters (``tanh(v/s)``) and so is printed and saved.
    """

    name: str
    value: Fn
    derivative: Fn
    scaled: bool = True

    def label(self, v: str, scale: float) -> str:
        if self.name == "abs_times":
            return f"{v}|{v}|"
        if self.scaled and scale != 1.0:
            return f"{self.name}({v}/{scale:g})"
        return f"{self.name}({v})"


_KINDS: dict[str, TermKind] = {}


def register_term_kind(name: str, value: Fn, derivative: Fn, *, scaled: bool = True) -> TermKind:
    """Register a term kind under ``name`` (a lower-case identifier); returns it.

    ``value(v, s)`` and ``derivative(v, s)`` take an array ``v`` and the scale ``s``
    and return arrays of ``v``'s shape; the derivative must be exact (the contract
    test checks it against central differences away from kinks).

    Examples
    --------
    >>> kind = register_term_kind("softsign", lambda v, s: v / (s + np.abs(v)),
    ...                           lambda v, s: s / (s + np.abs(v)) ** 2)
    >>> Term("softsign", 0, 2.0).label(["x1"])
    'softsign(x1/2)'
    """
    if not (isinstance(name, str) and name.isidentifier() and name.islower()):
        raise ValueError(f"A term kind's name must be a lower-case identifier, got {name!r}.")
    if not (callable(value) and callable(derivative)):
        raise TypeError(f"Term kind {name!r}: value and derivative must be callables.")
    kind = TermKind(name, value, derivative, scaled)
    _KINDS[name] = kind
    return kind


def get_term_kind(name: str) -> TermKind:
    """The registered kind ``name``; a `ValueError` naming the known kinds otherwise."""
    try:
        return _KINDS[name]
    except (KeyError, TypeError):
        raise ValueError(f"Unknown term kind {name!r}; known kinds: {list_term_kinds()}.") from None


def list_term_kinds() -> list[str]:
    """Names of the registered term kinds, sorted."""
    return sorted(_KINDS)


register_term_kind("sign", lambda v, s: np.sign(v), lambda v, s: np.zeros_like(v), scaled=False)
register_term_kind(
    "tanh", lambda v, s: np.tanh(v / s), lambda v, s: (1.0 - np.tanh(v / s) ** 2) / s
)
register_term_kind("abs", lambda v, s: np.abs(v), lambda v, s: np.sign(v), scaled=False)
register_term_kind("sin", lambda v, s: np.sin(v / s), lambda v, s: np.cos(v / s) / s)
register_term_kind("cos", lambda v, s: np.cos(v / s), lambda v, s: -np.sin(v / s) / s)
register_term_kind(
    "abs_times", lambda v, s: v * np.abs(v), lambda v, s: 2.0 * np.abs(v), scaled=False
)


@dataclass(frozen=True)
class Term:
    """A named extra basis function of one variable, safe to save in a model file.

    Parameters
    ----------
    kind : str
        A registered kind (`list_term_kinds`): ``"sign"``, ``"tanh"``, ``"abs"``,
        ``"sin"``, ``"cos"``, ``"abs_times"`` and any registered since.
        ``tanh``, ``sin`` and ``cos`` use ``v / scale``; ``abs_times`` is ``v |v|``.
    var : int
        Index of the variable in ``z = [x, u]`` (0-based).
    scale : float
        Scale for ``tanh``/``sin``/``cos`` (e.g. ``Term("tanh", 1, 0.01)`` is ``tanh(x2/0.01)``).

    Examples
    --------
    >>> t = Term("tanh", 1, 0.01)
    >>> t.label(["x1", "x2"])
    'tanh(x2/0.01)'
    >>> float(t(np.array([[0.0, 1.0]]))[0])
    1.0
    >>> float(t.derivative(np.array([[0.0, 0.0]]))[0])
    100.0
    """

    kind: str
    var: int
    scale: float = 1.0

    def __post_init__(self) -> None:
        get_term_kind(self.kind)
        if not (isinstance(self.var, int | np.integer) and self.var >= 0):
            raise ValueError(f"Term.var must be a non-negative variable index, got {self.var!r}.")
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise ValueError(f"Term.scale must be positive, got {self.scale!r}.")

    def _column(self, z: np.ndarray) -> np.ndarray:
        if self.var >= z.shape[1]:
            raise DataError(
                f"Term {self.kind} refers to variable index {self.var}, "
                f"but the data have {z.shape[1]} variables."
            )
        return z[:, self.var]

    def __call__(self, z: np.ndarray) -> np.ndarray:
        return get_term_kind(self.kind).value(self._column(z), self.scale)

    def derivative(self, z: np.ndarray) -> np.ndarray:
        """The exact derivative with respect to its variable, at each row of ``z``."""
        return get_term_kind(self.kind).derivative(self._column(z), self.scale)

    def label(self, names: Sequence[str]) -> str:
        v = names[self.var] if self.var < len(names) else f"z{self.var + 1}"
        return get_term_kind(self.kind).label(v, self.scale)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "var": int(self.var), "scale": float(self.scale)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Term:
        return cls(str(d["kind"]), int(d["var"]), float(d.get("scale", 1.0)))
