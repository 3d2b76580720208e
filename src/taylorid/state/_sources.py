"""Block sources of ``[theta | targets]`` rows for the one least-squares path.

In-memory trajectories (`piece_source`), Dask arrays (`dask_source`) and
re-readable chunks of a file (`chunk_source`) all become a
`taylorid.streaming.BlockSource`; a solver's ``solve_source`` then reduces
it, whatever it came from. The basis of each block is built inside the
block (on a worker, for Dask) from the raw columns, so the whole basis is
never held.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from ..basis._library import ActiveBasis
from ..exceptions import DataError
from ..solvers.streaming import BlockBuffers, DaskSource, SerialSource
from ..utils._validation import as_2d, check_consistent_length
from ._formulations import Piece

__all__ = [
    "chunk_source",
    "dask_inputs",
    "dask_source",
    "first_chunk",
    "output_source",
    "piece_source",
    "theta_gram",
]


def piece_source(
    pieces: Sequence[Piece], basis: ActiveBasis, chunk: int, *, with_y: bool
) -> SerialSource:
    """Rows ``[theta | targets (| y)]`` of every piece, ``chunk`` rows per block.

    Pieces with precomputed ``regressors`` (the integral form) contribute
    ``[regressors | targets]``. Blocks are built in a per-thread buffer, so a
    block is valid only until the next block of its thread: consumers reduce
    it at once (`SerialSource.reduce`) or copy it (`BlockSource.gather`).
    """
    L = basis.n_columns
    n_t = pieces[0].targets.shape[1] + (
        pieces[0].y.shape[1] if with_y and pieces[0].y is not None else 0
    )
    width = L + n_t
    total = sum(p.length for p in pieces)
    # Below two default blocks one thread is faster (no hand-off, no second arena);
    # above, blocks are balanced across the threads.
    threads = 1 if total < 2 * 65_536 else SerialSource.default_threads()
    chunk = max(min(chunk, -(-total // threads)), min(chunk, 4096))
    buffers = BlockBuffers()  # this fit's, freed with it

    def make(p: Piece, a: int, b: int) -> np.ndarray:
        if p.regressors is not None:
            return np.hstack([p.regressors[a:b], p.targets[a:b]])
        zb = p.z(a, b)
        cols = [p.targets[a:b]] + ([p.y[a:b]] if with_y and p.y is not None else [])
        if p.keep is not None:
            kb = p.keep[a:b]
            zb, cols = zb[kb], [c[kb] for c in cols]
        return _fill(buffers.get(zb.shape[0], width, capacity=chunk), basis, zb, cols)

    def factory() -> Iterator[Callable[[], np.ndarray]]:
        for p in pieces:
            for a in range(0, p.length, chunk):
                yield lambda p=p, a=a: make(p, a, a + chunk)

    return SerialSource(factory, width, threads=threads)


def _fill(
    M: np.ndarray, basis: ActiveBasis, z: np.ndarray, cols: Sequence[np.ndarray]
) -> np.ndarray:
    """Write ``[basis(z) | cols...]`` into the block ``M`` (rows of ``z``) and return it."""
    L = basis.n_columns
    basis.transform(z, out=M[:, :L])
    o = L
    for c in cols:
        M[:, o : o + c.shape[1]] = c
        o += c.shape[1]
    return M


def output_source(pieces: Sequence[Piece], basis: ActiveBasis, chunk: int) -> SerialSource:
    """Rows ``[theta | y]`` at the samples, for an output equation solved on its own."""
    return piece_source(
        [Piece(p.x, p.u, p.y, None, p.keep) for p in pieces if p.y is not None],
        basis,
        chunk,
        with_y=False,
    )


def theta_gram(pieces: Sequence[Piece], basis: ActiveBasis, chunk: int) -> tuple[np.ndarray, int]:
    """``theta^T theta`` over the samples of every piece, and the number of rows."""
    L = basis.n_columns

    def gram(z: np.ndarray) -> tuple[np.ndarray, int]:
        theta = basis.transform(z)
        return theta.T @ theta, theta.shape[0]

    G, n = np.zeros((L, L)), 0
    for p in pieces:
        for a in range(0, p.x.shape[0], chunk):
            g, k = gram(p.z(a, a + chunk))
            G += g
            n += k
    return G, n


def dask_inputs(
    x: Any, u: Any, x_dot: Any, t: Any, y: Any, *, discrete: bool
) -> tuple[Any, Any, Any, Any]:
    """States, inputs, targets and outputs as 2-D float Dask arrays, rows aligned.

    Targets are ``x_dot``, central differences from a scalar sampling
    interval ``t`` (``dask.array.gradient``), or the next states (``discrete``).
    """
    from ..utils._optional import require

    da = require("dask.array")

    def arr(a: Any) -> Any:
        if a is None:
            return None
        if hasattr(a, "to_dask_array"):
            a = a.to_dask_array(lengths=True)
        a = da.asarray(a).astype(np.float64)
        return a[:, None] if a.ndim == 1 else a

    X, U, XD, Y = arr(x), arr(u), arr(x_dot), arr(y)
    if discrete:
        return X[:-1], None if U is None else U[:-1], X[1:], None if Y is None else Y[:-1]
    if XD is not None:
        return X, U, XD, Y
    if t is not None and np.ndim(t) == 0:
        return X, U, da.gradient(X, float(t), axis=0), Y
    raise DataError("Dask fits need x_dot, a scalar sampling interval t, or time='discrete'.")


def dask_source(X: Any, U: Any, T: Any, Y: Any, basis: ActiveBasis) -> tuple[DaskSource, int]:
    """A source of blocks ``[theta | T (| Y)]`` over the row chunks of Dask arrays.

    Each task builds its block's basis from the raw columns and reduces it at
    once; the results are combined as a tree on the active scheduler.
    """
    m = 0 if U is None else U.shape[1]
    parts = [X] + ([U] if U is not None else []) + [T] + ([Y] if Y is not None else [])
    chunks = X.chunks[0]
    parts = [p.rechunk({0: chunks, 1: -1}) for p in parts]
    L = basis.n_columns

    def build(buf: np.ndarray, *blocks: np.ndarray) -> np.ndarray:
        z = np.asarray(np.hstack(blocks[: 1 + (m > 0)]), dtype=np.float64)
        return _fill(buf[: z.shape[0]], basis, z, blocks[1 + (m > 0) :])

    delayed_parts = [p.to_delayed().ravel() for p in parts]
    inputs = list(zip(*delayed_parts, strict=True))
    width = L + T.shape[1] + (0 if Y is None else Y.shape[1])
    return DaskSource(inputs, build, width), len(inputs)


def first_chunk(chunks: Any) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """States, inputs and outputs of the first block of ``chunks()`` (for the dimensions)."""
    if not callable(chunks):
        raise ValueError("chunks must be a callable that returns an iterator of row blocks.")
    first = next(iter(chunks()), None)
    if first is None:
        raise DataError("chunks() produced no data.")
    x0 = np.asarray(first[0], dtype=float)
    u0 = None if first[1] is None else np.asarray(first[1], dtype=float).reshape(len(x0), -1)
    y0 = None if len(first) < 4 or first[3] is None else np.asarray(first[3], dtype=float)
    return x0, u0, None if y0 is None else y0.reshape(len(x0), -1)


def chunk_source(
    chunks: Callable[[], Iterator[Any]],
    basis: ActiveBasis,
    names: tuple[list[str], list[str], list[str]],
    scale: np.ndarray,
) -> SerialSource:
    """Blocks from a re-startable ``chunks()`` of ``(x, u, x_dot[, y])`` row blocks.

    Every pass re-reads the chunks; ``scale`` accumulates max |x| per state.
    """
    s_names, i_names, o_names = names
    n, q = len(s_names), len(o_names)
    L = basis.n_columns

    def block(ch: Any) -> np.ndarray:
        xb = as_2d(ch[0], "x", names=s_names)
        ub = None if ch[1] is None else as_2d(ch[1], "u", allow_1d=True, names=i_names)
        xd = as_2d(ch[2], "x_dot", allow_1d=n == 1, names=s_names)
        cols = [xd]
        if q:
            if len(ch) < 4 or ch[3] is None:
                raise DataError("a chunk has no outputs, but the first one had.")
            cols.append(as_2d(ch[3], "y", allow_1d=True, names=o_names))
        check_consistent_length(x=xb, u=ub, x_dot=xd)
        np.maximum(scale, np.max(np.abs(xb), axis=0), out=scale)
        zb = xb if ub is None else np.hstack([xb, ub])
        return np.hstack([basis.transform(zb), *cols])

    def factory() -> Iterator[Callable[[], np.ndarray]]:
        for ch in chunks():
            yield lambda ch=ch: block(ch)

    return SerialSource(factory, L + n + q)
