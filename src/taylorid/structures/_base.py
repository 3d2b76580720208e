"""The `Structure` contract, the registry of structure kinds, and their shared file fields.

A structure maps a parameter vector ``theta`` to the state and output equations and
gives, for a batch of states, the next state (or the derivative stepped over one
sample), the output, and their exact Jacobians. Beyond the equations, a structure
answers every question the rest of the package would otherwise ask by type: how it is
written to a file and read back (`to_dict`, `from_dict`), where a free run starts
after an init window and what state the window measures (`run_start`,
`measured_state`), which compiled kernel runs it (`kernel`), and the rows of its
equations (`equation_rows`). No module outside this package tests a structure's
class.

`register_structure` adds a kind; a built-in kind cannot be replaced without
``replace=True``, and a class that lacks a method of the contract is refused when it
is registered, not when a file is read.
"""

from __future__ import annotations

from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from ..basis._library import MonomialLibrary
from ..files._modelfile import MAX_DIMENSION, Fields, terms_json
from ..utils._registry import Registry

__all__ = [
    "ATTRIBUTES",
    "CONTRACT",
    "Structure",
    "get_structure",
    "read_basis",
    "read_mask",
    "register_structure",
    "structure_kinds",
    "unregister_structure",
    "write_basis",
]


@runtime_checkable
class Structure(Protocol):
    """What a model structure gives: dimensions, parameters and exact one-step Jacobians.

    ``n``, ``m``, ``p`` are the numbers of states, inputs and outputs; ``n_params``
    the length of ``theta``. ``continuous`` says whether `rate` is a derivative
    (stepped by `evaluate` on the sample grid) or the next state. ``kind`` is the
    name it is registered and saved under; ``branch_kinds`` the kinds of its branches
    (``()`` for none) and ``has_hysteresis`` whether its last state is a hysteresis, which
    the equations' renderer writes out.
    """

    kind: ClassVar[str]
    has_hysteresis: ClassVar[bool]
    n: int
    m: int
    p: int
    n_params: int
    continuous: bool

    def split(self, theta: np.ndarray) -> tuple[Any, Any]:
        """The state equation's and the output equation's coefficients."""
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

    def to_dict(self, theta: np.ndarray) -> dict[str, Any]:
        """The structure and its parameters as JSON values (`from_dict` rebuilds both, exactly)."""
        ...

    @classmethod
    def from_dict(cls, r: Fields, frame: dict[str, Any]) -> tuple[Any, np.ndarray]:
        """The structure and ``theta`` from a file's fields, every field checked.

        ``frame`` holds what the system around it says: ``m``, ``p``, ``n`` (its state
        names' count), ``continuous``, ``dt`` and ``substeps``.
        """
        ...

    def run_start(self, init_window: int) -> int:
        """The first sample a free run simulates after an init window of that length."""
        ...

    def min_init_window(self) -> int:
        """The fewest samples an init window needs to determine the state."""
        ...

    def measured_state(self, U: np.ndarray, Y: np.ndarray, w: int) -> np.ndarray | None:
        """The state the first ``w`` samples hold outright (a lag window), else None."""
        ...

    def kernel(self) -> str | None:
        """The compiled kernel that runs this structure (``"state"``, ``"lagged"``) or None."""
        ...

    def equation_rows(self, theta: np.ndarray) -> list[tuple[str, np.ndarray, Any, int]]:
        """``(role, coefficient row, basis, index)`` of each equation, ``role`` ``"state"``,
        ``"output"`` or ``"lagged"``; the branches' weights are the row's last entries."""
        ...

    def linear_states(self) -> int:
        """The order of the linear model this structure extends (its initial-state start)."""
        ...

    def state_names(self, ys: list[str], us: list[str]) -> list[str]:
        """Its states' names, given the (scaled) outputs' and inputs' symbols."""
        ...

    def feature_names(
        self, states: list[str], us: list[str], ys: list[str]
    ) -> tuple[list[str], list[str]]:
        """The names of the columns of `coefficient_matrices`' two matrices."""
        ...

    def coefficient_matrices(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The Taylor coefficients of the state and the output equations (`coef_`,
        `coef_output_` of the estimator)."""
        ...


#: The methods a registered structure class must have (`register_structure` checks them).
CONTRACT = (
    "split",
    "evaluate",
    "rate",
    "output",
    "jacobians",
    "to_dict",
    "from_dict",
    "run_start",
    "min_init_window",
    "measured_state",
    "kernel",
    "equation_rows",
    "linear_states",
    "state_names",
    "feature_names",
    "coefficient_matrices",
)

#: The attributes a registered structure class must declare (`register_structure` checks them).
ATTRIBUTES = ("kind", "branch_kinds", "has_hysteresis")


def _kind_rule(kind: Any) -> str | None:
    if not isinstance(kind, str) or not kind or not kind.replace("-", "").isalnum():
        return "is a name of letters, digits and '-'"
    return None


def _check_structure(kind: str, cls: Any) -> None:
    """The structure contract: a class declaring ``kind``, every `CONTRACT` method and
    `ATTRIBUTES`."""
    if not isinstance(cls, type):
        raise TypeError(f"register_structure takes a class, got {type(cls).__name__}.")
    if getattr(cls, "kind", None) != kind:
        raise ValueError(
            f"{cls.__name__} declares kind {getattr(cls, 'kind', None)!r}, not {kind!r}."
        )
    missing = [name for name in CONTRACT if not callable(getattr(cls, name, None))]
    missing += [name for name in ATTRIBUTES if not hasattr(cls, name)]
    if missing:
        raise TypeError(
            f"{cls.__name__} cannot be a structure: it lacks {', '.join(missing)} "
            f"(the Structure contract: {', '.join(CONTRACT + ATTRIBUTES)})."
        )


_KINDS: Registry[type] = Registry(
    "structure kind", check=_check_structure, name_rule=_kind_rule, in_files=True
)


def register_structure(kind: str, cls: type | None = None, *, replace: bool = False) -> Any:
    """Register a structure class under ``kind`` (the name files store); usable as a decorator.

    The class must declare ``kind`` and have every method of the contract (`CONTRACT`,
    the `Structure` protocol), each callable: it is checked here, not when a file is
    read. A built-in kind is refused unless ``replace=True`` (a model file saved then
    records the replacement).

    Examples
    --------
    >>> from taylorid.structures import structure_kinds
    >>> sorted(structure_kinds())
    ['branched', 'branched-lagged', 'hysteretic', 'lagged', 'state-space']
    >>> register_structure("lagged", object)
    Traceback (most recent call last):
    ...
    ValueError: structure kind 'lagged' is built in; pass replace=True to replace it.
    """
    if cls is None:
        return lambda c: register_structure(kind, c, replace=replace)
    return _KINDS.add(kind, cls, replace=replace)


def builtin(cls: type) -> type:
    """Register one of the package's own structures (a kind nobody replaces by accident)."""
    return _KINDS.add(cls.kind, cls, builtin=True)  # type: ignore[attr-defined]


def unregister_structure(kind: str) -> None:
    """Remove a kind registered with `register_structure` (a built-in kind stays, or gets
    its own class back if it was replaced)."""
    _KINDS.remove(kind)


def structure_kinds() -> dict[str, type]:
    """The registered structure kinds and their classes."""
    return dict(_KINDS)


def get_structure(kind: str) -> type:
    """The class registered as ``kind``; a `ValueError` naming the known kinds."""
    if kind not in _KINDS:
        raise ValueError(f"Unknown structure kind {kind!r}; known: {', '.join(sorted(_KINDS))}.")
    return _KINDS[kind]


# ------------------------------------------------------------ shared file fields
def write_basis(lib: MonomialLibrary) -> dict[str, Any]:
    """A built basis as JSON values: its degrees, variables and extra terms."""
    return {
        "degrees": [int(d) for d in lib.degrees_],
        "n_vars": int(lib.n_features_in_),
        "terms": terms_json(lib),
    }


def read_basis(r: Fields, key: str) -> MonomialLibrary:
    """The basis ``key`` of a file, its size checked against the budget before it is built."""
    sub = r.sub(key)
    n_vars = sub.integer("n_vars", 0, MAX_DIMENSION * MAX_DIMENSION)
    degrees = sub.ints("degrees", None, 0, 64)
    if not degrees or len(set(degrees)) != len(degrees):
        raise sub.fail("degrees", f"must list distinct degrees; got {degrees}.")
    sub.basis_budget("degrees", n_vars, degrees, False)
    terms = sub.terms("terms", max(n_vars, 1))
    return MonomialLibrary(tuple(degrees), False, terms or None).build(n_vars)


def read_mask(r: Fields, key: str, shape: tuple[int, ...]) -> np.ndarray:
    """A 0/1 array of ``shape`` as booleans."""
    a = r.array(key, shape)
    if not np.all((a == 0) | (a == 1)):
        raise r.fail(key, "must hold only 0 and 1.")
    return a.astype(bool)


def add_param_jacobian(out: np.ndarray, phi: np.ndarray, rows, cols, offset: int) -> None:
    """Add d(M phi)_i / d(theta) in place, theta being the free entries (rows, cols) of M."""
    out[:, rows, offset + np.arange(len(rows))] += phi[:, cols]
