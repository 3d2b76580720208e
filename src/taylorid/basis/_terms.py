"""Named extra terms beside the Taylor monomials, and the one registry of their kinds.

A term kind is a function of one variable ``v`` and a positive scale ``s`` with its
exact derivative. Registering it (`register_term_kind`) is all a new kind needs:
`Term` accepts it, the basis evaluates it and its Jacobian (exactly, so
simulation-error fits get exact gradients through it), both estimators take it as an
extra term, and the model files save and read it by name. Nothing is ever read
back as code: a file names a registered kind, never a function.

The paper's friction structure is here: ``sign`` (Coulomb), ``tanh`` (a smooth
sign, ``tanh(v/s)``), ``abs``, ``abs_times`` (``v|v|``, quadratic drag) and the
periodic ``sin``/``cos`` (a pendulum's gravity). ``softplus`` (``log(1 + e^(v/s))``, a
smoothed ``max(v/s, 0)`` with its corner ``s`` wide) is a hinge: beside the linear part, a
smooth clip, such as a tank's level at its overflow.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import DataError
from ..utils._registry import Registry, origin

__all__ = [
    "Term",
    "TermKind",
    "builtin_term_kind",
    "get_term_kind",
    "list_term_kinds",
    "register_term_kind",
    "unregister_term_kind",
]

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


_PROBE = np.linspace(-2.0, 2.0, 9)


def _term_name(name: Any) -> str | None:
    if not (isinstance(name, str) and name.isidentifier() and name.islower()):
        return "must be a lower-case identifier"
    return None


def _check_kind(name: str, kind: TermKind) -> None:
    """The term-kind protocol, on a probe: both functions give real arrays of ``v``'s shape."""
    for role, fn in (("value", kind.value), ("derivative", kind.derivative)):
        if not callable(fn):
            raise TypeError(f"Term kind {name!r}: value and derivative must be callables.")
        try:
            with np.errstate(all="ignore"):  # the probe crosses 0, where kinds may have poles
                out = np.asarray(fn(_PROBE.copy(), 0.7))
        except Exception as exc:  # any failure on the probe refuses the kind
            raise TypeError(
                f"Term kind {name!r}: {role}(v, s) fails on a probe array "
                f"({type(exc).__name__}: {str(exc)[:80]})."
            ) from None
        if out.shape != _PROBE.shape or out.dtype.kind not in "fiub":
            raise TypeError(
                f"Term kind {name!r}: {role}(v, s) must return a real array of v's shape "
                f"{_PROBE.shape}; on a probe it returned {out.dtype} of shape {out.shape}."
            )


_KINDS: Registry[TermKind] = Registry(
    "term kind",
    check=_check_kind,
    name_rule=_term_name,
    in_files=True,
    describe=lambda kind: f"{origin(kind.value)} and {origin(kind.derivative)}",
)


def register_term_kind(
    name: str, value: Fn, derivative: Fn, *, scaled: bool = True, replace: bool = False
) -> TermKind:
    """Register a term kind under ``name`` (a lower-case identifier); returns it.

    ``value(v, s)`` and ``derivative(v, s)`` take an array ``v`` and the scale ``s``
    and return arrays of ``v``'s shape (checked on a probe here); the derivative must
    be exact (the contract test checks it against central differences away from
    kinks). A built-in kind (``tanh``...) is replaced only with ``replace=True``; a
    model file saved then records the replacement, and one saved with the built-in
    kind is refused while it is replaced (it would compute something else).

    Examples
    --------
    >>> kind = register_term_kind("softsign", lambda v, s: v / (s + np.abs(v)),
    ...                           lambda v, s: s / (s + np.abs(v)) ** 2)
    >>> Term("softsign", 0, 2.0).label(["x1"])
    'softsign(x1/2)'
    >>> register_term_kind("tanh", np.sin, np.cos)
    Traceback (most recent call last):
    ...
    ValueError: term kind 'tanh' is built in; pass replace=True to replace it.
    """
    return _KINDS.add(name, TermKind(name, value, derivative, scaled), replace=replace)


def unregister_term_kind(name: str) -> None:
    """Remove a registered kind; a replaced built-in kind gets its own functions back."""
    _KINDS.remove(name)


def builtin_term_kind(name: str) -> TermKind:
    """The package's own kind ``name`` (what branches compute), whatever replaced it."""
    return _KINDS.builtin(name)


def get_term_kind(name: str) -> TermKind:
    """The registered kind ``name``; a `ValueError` naming the known kinds otherwise."""
    try:
        return _KINDS[name]
    except (KeyError, TypeError):
        raise ValueError(f"Unknown term kind {name!r}; known kinds: {list_term_kinds()}.") from None


def list_term_kinds() -> list[str]:
    """Names of the registered term kinds, sorted."""
    return sorted(_KINDS)


def _builtin(name: str, value: Fn, derivative: Fn, *, scaled: bool = True) -> None:
    _KINDS.add(name, TermKind(name, value, derivative, scaled), builtin=True)


_builtin("sign", lambda v, s: np.sign(v), lambda v, s: np.zeros_like(v), scaled=False)
_builtin("tanh", lambda v, s: np.tanh(v / s), lambda v, s: (1.0 - np.tanh(v / s) ** 2) / s)
_builtin("abs", lambda v, s: np.abs(v), lambda v, s: np.sign(v), scaled=False)
_builtin("sin", lambda v, s: np.sin(v / s), lambda v, s: np.cos(v / s) / s)
_builtin("cos", lambda v, s: np.cos(v / s), lambda v, s: -np.sin(v / s) / s)
_builtin("abs_times", lambda v, s: v * np.abs(v), lambda v, s: 2.0 * np.abs(v), scaled=False)
_builtin(
    "softplus",
    lambda v, s: np.logaddexp(0.0, v / s),
    lambda v, s: 0.5 * (1.0 + np.tanh(0.5 * v / s)) / s,  # the logistic, without overflow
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
