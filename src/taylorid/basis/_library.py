"""The multivariable Taylor basis: all monomials of chosen degrees, plus named extra terms.

For ``p`` variables ``z = [x1 ... xn, u1 ... um]`` the degree-``k`` block
``z^[k]`` holds every monomial of total degree ``k`` in the paper's order,
which is that of ``itertools.combinations_with_replacement`` over variable
indices: ``z1^3, z1^2 z2, ..., z1^2 zp, z1 z2^2, z1 z2 z3, ..., zp^3``. It has
``C(p + k - 1, k)`` columns (the paper's "c(n, k)" is this multiset count).
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import DataError
from ..utils import _memory
from ..utils._params import ParamsMixin
from ..utils._validation import as_2d, check_is_fitted
from ._kernel import BLOCK_ROWS, compiled
from ._terms import Term

__all__ = ["ActiveBasis", "MonomialLibrary", "Term", "n_features", "term_support"]

#: Rows evaluated at a time; keeps the transposed scratch (L x rows) in cache.
_ROW_CHUNK = 1024

#: Fewest rows the compiled kernel is called for: below it a call's dispatch outweighs it.
KERNEL_ROWS = 256


#: Most basis columns a library builds (its Gram matrix is 3.2 GB at this size).
MAX_COLUMNS = 20_000
#: Highest total degree accepted.
MAX_DEGREE = 64


def n_features(p: int, degrees: Sequence[int] = (1, 3), include_bias: bool = False) -> int:
    """Number of basis columns for ``p`` variables, before anything is built.

    ``sum_k C(p + k - 1, k)`` over the degrees (degree 0 counts one column).

    Examples
    --------
    >>> n_features(6, (1, 3))
    62
    >>> n_features(6, (0, 1, 2, 3))
    84
    """
    degs = _normalise_degrees(degrees, include_bias)
    return sum(math.comb(p + k - 1, k) for k in degs)


def _normalise_degrees(degrees: Sequence[int] | int, include_bias: bool) -> tuple[int, ...]:
    """Degrees as a tuple of distinct non-negative ints; nothing is coerced.

    ``"12"``, ``(1.5,)`` and ``(True,)`` are refused rather than read as
    ``(1, 2)``, ``(1,)`` and ``(1,)``.
    """

    def is_int(d: Any) -> bool:
        return isinstance(d, int | np.integer) and not isinstance(d, bool | np.bool_)

    if is_int(degrees):
        degrees = tuple(range(1, int(degrees) + 1))  # type: ignore[arg-type]
    if isinstance(degrees, str | bytes) or not isinstance(degrees, Sequence | np.ndarray):
        raise ValueError(f"degrees must be a sequence of integers, e.g. (1, 3); got {degrees!r}.")
    bad = [d for d in degrees if not is_int(d)]
    if bad:
        raise ValueError(f"degrees must be integers, e.g. (1, 3); got {bad[0]!r} in {degrees!r}.")
    degs = tuple(int(d) for d in degrees)
    if not degs:
        raise ValueError("degrees must name at least one degree, e.g. (1, 3).")
    if any(d < 0 for d in degs):
        raise ValueError(f"degrees must be non-negative, got {degs}.")
    if max(degs) > MAX_DEGREE:
        raise ValueError(f"degrees must be at most {MAX_DEGREE}, got {max(degs)}.")
    if len(set(degs)) != len(degs):
        raise ValueError(f"degrees must not repeat, got {degs}.")
    if include_bias and 0 not in degs:
        degs = (0, *degs)
    return degs


def _extra_jacobian(fn: Callable[..., Any], term: Term | None, z: np.ndarray) -> np.ndarray:
    """d(term)/dz (N, p): exact for a registered `Term`, central differences for a callable."""
    n, p = z.shape
    out = np.zeros((n, p))
    if term is not None:
        out[:, term.var] = term.derivative(z)
        return out
    for j in range(p):
        h = 1e-6 * max(1.0, float(np.max(np.abs(z[:, j]))))
        zp, zm = z.copy(), z.copy()
        zp[:, j] += h
        zm[:, j] -= h
        out[:, j] = (np.asarray(fn(zp)) - np.asarray(fn(zm))).reshape(-1) / (2 * h)
    return out


@dataclass(frozen=True)
class _ColumnPlan:
    """What a library's columns are for ``p`` variables: it depends on ``(p, degrees)`` only."""

    powers: np.ndarray  # read-only (n_monomials, p) exponents
    steps: dict[int, list[tuple[int, int, int, int]]]
    block_size: dict[int, int]
    offsets: dict[int, int]


@functools.lru_cache(maxsize=64)
def _column_plan(p: int, degs: tuple[int, ...]) -> _ColumnPlan:
    """Exponents and the evaluation plan, made once per ``(p, degrees)`` in a process.

    For degree k, the columns starting with variable i are z_i times the tail
    of the degree-(k-1) block starting at variable i.
    """
    rows = []
    for k in degs:
        for c in itertools.combinations_with_replacement(range(p), k):
            r = np.zeros(p, dtype=np.int64)
            for i in c:
                r[i] += 1
            rows.append(r)
    powers = np.array(rows, dtype=np.int64).reshape(len(rows), p)
    powers.flags.writeable = False
    kmax = max(degs)
    steps: dict[int, list[tuple[int, int, int, int]]] = {}
    for k in range(2, kmax + 1):
        prev = list(itertools.combinations_with_replacement(range(p), k - 1))
        cur = list(itertools.combinations_with_replacement(range(p), k))
        row = []
        for i in range(p):
            a = next(j for j, c in enumerate(cur) if c[0] == i)
            b = a + sum(1 for c in cur if c[0] == i)
            tail = next(j for j, c in enumerate(prev) if c[0] >= i)
            row.append((i, a, b, tail))
        steps[k] = row
    block_size = {k: math.comb(p + k - 1, k) for k in range(0, kmax + 1)}
    offsets, off = {}, 0
    for k in degs:
        offsets[k] = off
        off += block_size[k]
    return _ColumnPlan(powers, steps, block_size, offsets)


@functools.lru_cache(maxsize=256)
def _monomial_names(p: int, degs: tuple[int, ...], names: tuple[str, ...]) -> tuple[str, ...]:
    """Readable monomial names (``'x1^2 x2'``, ``'1'``), made once per variables and degrees."""
    out = []
    for row in _column_plan(p, degs).powers:
        parts = [names[i] if e == 1 else f"{names[i]}^{e}" for i, e in enumerate(row) if e]
        out.append(" ".join(parts) if parts else "1")
    return tuple(out)


def _recursion_plan(
    p: int, kmax: int, powers: np.ndarray
) -> tuple[list[tuple[np.ndarray, np.ndarray, slice]], np.ndarray, int]:
    """Every monomial of degree 0..kmax as (parent monomial) x (one variable).

    Returns, per degree, the parents' indices, the variables and the slice the
    degree occupies in the full list (index 0 is the constant), then the
    indices of the library's own monomials (``powers``) in that list.
    """
    full: list[tuple[int, ...]] = [()]
    index = {(): 0}
    blocks = []
    for k in range(1, kmax + 1):
        combos = list(itertools.combinations_with_replacement(range(p), k))
        start = len(full)
        par = np.array([index[c[1:]] for c in combos], dtype=np.intp)
        var = np.array([c[0] for c in combos], dtype=np.intp)
        for c in combos:
            index[c] = len(full)
            full.append(c)
        blocks.append((par, var, slice(start, len(full))))
    key = {tuple(np.repeat(np.arange(p), row)): i for i, row in enumerate(powers)}
    select = np.empty(len(powers), dtype=np.intp)
    for combo, i in key.items():
        select[i] = index[combo]
    return blocks, select, len(full)


class MonomialLibrary(ParamsMixin):
    """Monomials of chosen total degrees over ``p`` variables, plus extra terms.

    Parameters
    ----------
    degrees : sequence of int or int, default (1, 3)
        Total degrees to include, in this order. An int ``k`` means ``(1, ..., k)``.
        The paper's robot model uses ``(1, 3)``: odd terms only.
    include_bias : bool, default False
        Prepend the constant column (degree 0) if ``degrees`` does not include 0.
    extra_terms : sequence, optional
        Extra columns appended after the monomials: `Term` objects, or
        ``(name, callable)`` pairs where ``callable(z)`` maps the ``(N, p)``
        array ``z`` to an ``(N,)`` array. Only `Term` objects can be saved in
        model files.

    Attributes
    ----------
    n_features_in_ : int
        Number of variables ``p``.
    powers_ : ndarray of shape (n_monomials, p)
        Integer exponents of each monomial column (extra terms follow them).
    n_output_features_ : int
        Number of columns ``L`` (monomials plus extra terms).

    Examples
    --------
    >>> lib = MonomialLibrary(degrees=(1, 2)).fit(np.zeros((1, 2)))
    >>> lib.get_feature_names(["a", "b"])
    ['a', 'b', 'a^2', 'a b', 'b^2']
    >>> lib.transform(np.array([[2.0, 3.0]]))
    array([[2., 3., 4., 6., 9.]])
    """

    def __init__(
        self,
        degrees: Sequence[int] | int = (1, 3),
        include_bias: bool = False,
        extra_terms: Sequence[Any] | None = None,
    ) -> None:
        self.degrees = degrees
        self.include_bias = include_bias
        self.extra_terms = extra_terms

    # ------------------------------------------------------------------ fitting
    def fit(self, z: Any, y: Any = None) -> MonomialLibrary:
        """Learn the number of variables from ``z`` (N, p) and build the evaluation plan."""
        z = as_2d(z, "z")
        return self.build(z.shape[1])

    def build(self, p: int) -> MonomialLibrary:
        """Fit for ``p`` variables without data: the column plan depends only on ``p``.

        Examples
        --------
        >>> MonomialLibrary(degrees=(1, 3)).build(6).n_output_features_
        62
        """
        degs = _normalise_degrees(self.degrees, self.include_bias)
        L = n_features(int(p), degs)
        if L > MAX_COLUMNS:
            raise DataError(
                f"degrees {degs} over {p} variables make {L:,} basis columns; the limit is "
                f"{MAX_COLUMNS:,} (the Gram matrix alone would take {L * L * 8 / 2**30:,.0f} "
                f"GiB). Use lower degrees or fewer variables."
            )
        self._degrees = degs
        self.n_features_in_ = int(p)
        self._extra = self._check_extra_terms(p)
        plan = _column_plan(int(p), degs)
        self.powers_ = plan.powers
        self.n_output_features_ = self.powers_.shape[0] + len(self._extra)
        self._plan, self._block_size, self._offsets = plan.steps, plan.block_size, plan.offsets
        self._recursion: Any = None  # the Jacobian's and the kernel's plan, built on first use
        return self

    def _check_extra_terms(self, p: int) -> list[tuple[str | None, Callable[..., Any], Any]]:
        out = []
        for i, term in enumerate(self.extra_terms or ()):
            if isinstance(term, Term):
                if term.var >= p:
                    raise ValueError(
                        f"extra_terms[{i}] = {term} refers to variable index {term.var}, "
                        f"but there are only {p} variables (states then inputs)."
                    )
                out.append((None, term, term))
            elif (
                isinstance(term, tuple)
                and len(term) == 2
                and isinstance(term[0], str)
                and callable(term[1])
            ):
                out.append((term[0], term[1], None))
            else:
                raise ValueError(
                    f"extra_terms[{i}] must be a Term or a (name, callable) pair, got {term!r}."
                )
        return out

    # -------------------------------------------------------------- evaluation
    def n_bytes(self, n_samples: int) -> int:
        """Bytes of the float64 basis for ``n_samples`` rows."""
        check_is_fitted(self, "powers_")
        return int(n_samples) * self.n_output_features_ * 8

    def transform(self, z: Any, out: np.ndarray | None = None) -> np.ndarray:
        """Evaluate the basis on ``z`` (N, p), returning an (N, L) float64 array.

        Each degree-``k`` column is one degree-``(k-1)`` column times one
        variable, written in place into one preallocated array.
        """
        check_is_fitted(self, "powers_")
        z = as_2d(z, "z")
        n, p = z.shape
        if p != self.n_features_in_:
            raise DataError(f"Expected {self.n_features_in_} variables in z, got {p}.")
        L = self.n_output_features_
        if out is None:
            need = n * L * 8
            avail = _memory.available_memory()
            if avail is not None and need > avail:
                raise MemoryError(
                    f"The basis would need N x L x 8 = {n} x {L} x 8 bytes = {need / 1e9:.2f} GB, "
                    f"more than the {avail / 1e9:.2f} GB available. Evaluate it in row blocks "
                    f"(TaylorModel.fit(..., chunk_size=100_000) does), or use fewer variables "
                    f"or lower degrees."
                )
            out = np.empty((n, L), dtype=np.float64)
        elif out.shape != (n, L) or out.dtype != np.float64:
            raise ValueError(f"out must be a float64 array of shape {(n, L)}, got {out.shape}.")
        self._transform_rows(z, out)
        return out

    def _transform_rows(self, z: np.ndarray, out: np.ndarray) -> None:
        """Monomial columns of ``z`` into ``out``, through a cache-sized transposed scratch.

        In the scratch every column of the basis is a contiguous row of
        ``_ROW_CHUNK`` samples, so each degree-``k`` block for variable ``i``
        is one contiguous multiply of a tail of the degree-``(k-1)`` rows by
        row ``i``; the block is then copied, transposed, into ``out``.
        """
        n, p = z.shape
        kernel = compiled() if n >= KERNEL_ROWS else None
        if kernel is not None:
            par, var, select = self._flat_plan()
            kernel(np.ascontiguousarray(z, dtype=np.float64), par, var, select, out, BLOCK_ROWS)
            self._extra_columns(z, out)
            return
        degs = self._degrees
        kmax = max(degs)
        size = self._block_size
        start, total = {}, 0
        for k in range(1, kmax + 1):
            start[k] = total
            total += size[k]
        scratch = np.empty((max(total, 1), min(_ROW_CHUNK, n)))
        for r0 in range(0, n, _ROW_CHUNK):
            r1 = min(r0 + _ROW_CHUNK, n)
            T = scratch[:, : r1 - r0]
            if kmax >= 1:
                T[:p] = z[r0:r1].T
            for k in range(2, kmax + 1):
                lo, cur = start[k - 1], start[k]
                for i, a, b, tail in self._plan[k]:
                    np.multiply(T[lo + tail : lo + size[k - 1]], T[i], out=T[cur + a : cur + b])
            for k in degs:
                o = self._offsets[k]
                if k == 0:
                    out[r0:r1, o] = 1.0
                else:
                    out[r0:r1, o : o + size[k]] = T[start[k] : start[k] + size[k]].T
        self._extra_columns(z, out)

    def _recursion_(self) -> tuple[list, np.ndarray, int]:
        """Every monomial up to the top degree as parent times variable (`_recursion_plan`),
        built on first use: the Jacobian's plan and the compiled kernel's."""
        if self._recursion is None:
            self._recursion = _recursion_plan(self.n_features_in_, max(self._degrees), self.powers_)
        return self._recursion

    def _flat_plan(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The compiled kernel's plan: the recursion's (parent, variable) per monomial of the
        full list as two arrays, and where the library's own columns are in that list."""
        blocks, select, total = self._recursion_()
        par, var = np.zeros(total, dtype=np.intp), np.zeros(total, dtype=np.intp)
        for bpar, bvar, where in blocks:
            par[where], var[where] = bpar, bvar
        return par, var, select

    def _extra_columns(self, z: np.ndarray, out: np.ndarray) -> None:
        """The extra terms' columns, after the monomials."""
        n = z.shape[0]
        base = self.powers_.shape[0]
        for j, (name, fn, _) in enumerate(self._extra):
            col = np.asarray(fn(z), dtype=np.float64).reshape(-1)
            if col.shape[0] != n:
                label = name or str(fn)
                raise DataError(
                    f"extra term {label!r} returned {col.shape[0]} values for {n} samples."
                )
            out[:, base + j] = col

    def fit_transform(self, z: Any, y: Any = None) -> np.ndarray:
        """``fit(z)`` then ``transform(z)``."""
        return self.fit(z).transform(z)

    def jacobian(self, z: Any) -> np.ndarray:
        """Derivatives of the monomial columns: array (N, L_monomials, p).

        ``d/dz_j prod_i z_i^a_i = a_j z_j^(a_j - 1) prod_{i != j} z_i^a_i``.
        Registered terms have exact derivatives; a plain callable term, central differences.
        """
        check_is_fitted(self, "powers_")
        z = as_2d(z, "z")
        P = self.powers_
        n, p = z.shape
        jac = np.empty((n, self.n_output_features_, p))
        for j in range(p):
            Pj = P.copy()
            coef = Pj[:, j].astype(float)
            Pj[:, j] = np.maximum(Pj[:, j] - 1, 0)
            jac[:, : P.shape[0], j] = coef * np.prod(z[:, None, :] ** Pj[None, :, :], axis=2)
        base = P.shape[0]
        for k, (_, fn, term) in enumerate(self._extra):
            jac[:, base + k] = _extra_jacobian(fn, term, z)
        return jac

    def transform_jacobian(
        self, z: Any, *, jacobian: bool = True, check: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Columns and their exact derivatives at a batch of points: (N, L) and (N, L, p).

        Meant for small batches in inner loops (simulation with sensitivities):
        every monomial is a lower-degree one times one variable, so values and
        derivatives follow by the product rule, with no powers and no division.
        Registered terms (`Term`) have exact derivatives; only a user's plain
        ``(name, callable)`` term is differentiated by central differences. ``jacobian=False``
        returns ``None`` for the derivatives; ``check=False`` skips the input
        checks, for inner loops over data already checked.

        Examples
        --------
        >>> lib = MonomialLibrary(degrees=(1, 2)).build(2)
        >>> theta, jac = lib.transform_jacobian(np.array([[2.0, 3.0]]))
        >>> theta
        array([[2., 3., 4., 6., 9.]])
        >>> jac[0, 3]  # d(a b)/d(a, b)
        array([3., 2.])
        """
        check_is_fitted(self, "powers_")
        if check:
            z = as_2d(z, "z")
            if z.shape[1] != self.n_features_in_:
                raise DataError(f"Expected {self.n_features_in_} variables in z, got {z.shape[1]}.")
        n, p = z.shape
        blocks, select, size = self._recursion_()
        M = np.empty((n, size))
        M[:, 0] = 1.0
        D = np.zeros((n, size, p)) if jacobian else None
        for par, var, sl in blocks:
            Mp = M[:, par]
            zv = z[:, var]
            np.multiply(Mp, zv, out=M[:, sl])
            if D is not None:
                np.multiply(D[:, par], zv[:, :, None], out=D[:, sl])
                D[:, sl.start + np.arange(len(par)), var] += Mp
        theta = M[:, select]
        jac = D[:, select] if D is not None else None
        if self._extra:
            ext = np.empty((n, len(self._extra)))
            ext_jac = np.zeros((n, len(self._extra), p)) if jacobian else None
            for k, (_, fn, term) in enumerate(self._extra):
                ext[:, k] = np.asarray(fn(z), dtype=np.float64).reshape(-1)
                if ext_jac is not None:
                    ext_jac[:, k] = _extra_jacobian(fn, term, z)
            theta = np.hstack([theta, ext])
            if jac is not None:
                jac = np.concatenate([jac, ext_jac], axis=1)
        return theta, jac

    # ------------------------------------------------------------------- names
    def transform_points(self, z: np.ndarray) -> np.ndarray:
        """All columns at a few points ``z`` (B, p), by powers: cheaper than `transform` for B ~ 1.

        No input checks: for inner loops (simulation, exporters) on checked data.

        Examples
        --------
        >>> MonomialLibrary(degrees=(1, 2)).build(2).transform_points(np.array([[2.0, 3.0]]))
        array([[2., 3., 4., 6., 9.]])
        """
        theta = np.prod(z[:, None, :] ** self.powers_[None, :, :], axis=2)
        if self._extra:
            extra = np.column_stack([np.asarray(fn(z), dtype=float) for _, fn, _ in self._extra])
            theta = np.hstack([theta, extra])
        return theta

    def get_feature_names(self, input_names: Sequence[str] | None = None) -> list[str]:
        """Readable names of the columns, e.g. ``'x1^2 x2'``; ``'1'`` for the constant."""
        check_is_fitted(self, "powers_")
        p = self.n_features_in_
        names = list(input_names) if input_names is not None else [f"z{i + 1}" for i in range(p)]
        if len(names) != p:
            raise ValueError(f"Expected {p} input names, got {len(names)}.")
        out = list(_monomial_names(p, self._degrees, tuple(str(v) for v in names)))
        for name, _, term in self._extra:
            out.append(term.label(names) if term is not None else name)
        return out

    @property
    def degrees_(self) -> tuple[int, ...]:
        """Degrees actually used (with 0 first when ``include_bias``)."""
        check_is_fitted(self, "powers_")
        return self._degrees

    @property
    def linear_columns_(self) -> np.ndarray:
        """Indices of the degree-1 columns, in variable order (empty without degree 1).

        Examples
        --------
        >>> MonomialLibrary(degrees=(0, 1, 2)).build(2).linear_columns_
        array([1, 2])
        """
        check_is_fitted(self, "powers_")
        P = self.powers_
        rows = np.flatnonzero(P.sum(axis=1) == 1)
        return rows[np.argsort(np.argmax(P[rows], axis=1))]

    @property
    def terms_(self) -> list[Term | None]:
        """The extra terms: a `Term`, or ``None`` for an unregistered callable."""
        check_is_fitted(self, "powers_")
        return [t for _, _, t in self._extra]


def term_support(
    library: MonomialLibrary, names: Sequence[str], keep_terms: Any = None, drop_terms: Any = None
) -> np.ndarray:
    """Boolean mask of the columns of a built ``library`` kept by ``keep_terms``/``drop_terms``.

    Each is ``"odd"`` or ``"even"`` (monomials of that total degree; extra
    terms stay with ``keep_terms``), a term name, or a list of names as in
    ``library.get_feature_names(names)``.

    Examples
    --------
    >>> lib = MonomialLibrary(degrees=(1, 2, 3)).build(1)
    >>> term_support(lib, ["x"], keep_terms="odd").tolist()
    [True, False, True]
    """
    feats = library.get_feature_names(list(names))
    L = len(feats)
    n_mono = library.powers_.shape[0]
    degree = np.concatenate([library.powers_.sum(axis=1), np.full(L - n_mono, -1)])

    def pick(spec: Any, what: str) -> np.ndarray:
        if isinstance(spec, str) and spec in ("odd", "even"):
            return (degree % 2 == (1 if spec == "odd" else 0)) & (degree >= 0)
        if isinstance(spec, str):
            spec = [spec]
        mask = np.zeros(L, dtype=bool)
        for term in spec:
            if term not in feats:
                raise ValueError(
                    f"{what} names a term {term!r} that is not in the basis; terms are "
                    f"named like {feats[: min(4, L)]}."
                )
            mask[feats.index(term)] = True
        return mask

    support = np.ones(L, dtype=bool)
    if keep_terms is not None:
        support = pick(keep_terms, "keep_terms")
        support[degree < 0] |= keep_terms in ("odd", "even")  # extra terms stay
    if drop_terms is not None:
        support &= ~pick(drop_terms, "drop_terms")
    if not support.any():
        raise ValueError("keep_terms/drop_terms leave no basis term.")
    return support


class ActiveBasis:
    """The columns of a built `MonomialLibrary` that a model keeps (``support``).

    Examples
    --------
    >>> lib = MonomialLibrary(degrees=(1, 2)).build(2)
    >>> basis = ActiveBasis(lib, np.array([True, True, False, False, True]))
    >>> basis.transform(np.array([[2.0, 3.0]])).tolist()
    [[2.0, 3.0, 9.0]]
    """

    def __init__(self, library: MonomialLibrary, support: np.ndarray) -> None:
        self.library = library
        self.support = np.asarray(support, dtype=bool)
        self.n_columns = int(self.support.sum())
        self._all = bool(self.support.all())

    def transform(self, z: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The kept columns at every row of ``z``, written into ``out`` if given."""
        if self._all:
            return self.library.transform(z, out=out)
        theta = self.library.transform(z)[:, self.support]
        if out is None:
            return theta
        out[...] = theta
        return out

    def points(self, z: np.ndarray) -> np.ndarray:
        """The kept columns at a few points (`MonomialLibrary.transform_points`)."""
        theta = self.library.transform_points(z)
        return theta if self._all else theta[:, self.support]
