"""The windows' squared error and Gauss-Newton sums, chunk by chunk, in process or on Dask.

Levenberg-Marquardt needs three things of the windows' residuals ``r`` and
Jacobian ``J``: ``r'r``, ``J'J`` and ``J'r``. Each is a sum over windows, so
the windows are cut into chunks whose Jacobian stays within `CHUNK_BYTES`, and
the chunks' sums are added. The optimiser's memory then no longer grows with
the record: a 10^7-sample record holds its windows' inputs and outputs and one
chunk's Jacobian at a time, not a Jacobian of 10^7 rows.

`WindowSums` runs the chunks in this process (the compiled kernel spreads each
chunk's windows over the cores, BLAS its Gram product), or, given a
``dask.distributed`` client, on the cluster's workers: the chunks are
scattered once (chunks of `CLUSTER_CHUNK_BYTES`, at least two per worker),
each evaluation sends the parameters, every worker simulates its chunks and
returns their sums, and the sums are added as a binary tree of tasks, as the
least-squares path reduces its blocks (`taylorid.solvers.streaming.DaskSource`).
Re-estimating the windows' initial states runs on the workers too, so the
windows never travel back.

With one chunk the sums are those of the whole Jacobian, bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..solvers._lm import residual_sums
from ..utils._optional import is_dask
from ..utils._threads import one_blas_thread
from ._kernels import active_kernel
from ._windows import Windows, refresh_initial_states, window_residuals

__all__ = [
    "CHUNK_BYTES",
    "CLUSTER_CHUNK_BYTES",
    "WindowSums",
    "chunk_sums",
    "chunk_windows",
    "dask_client",
    "run_location",
    "windows_per_chunk",
]

#: Most bytes of one chunk's output Jacobian (B, W, p, P); its flattened copy after the
#: burn-in is as large again. 128 MiB: Silverbox's and Bouc-Wen's benchmark windows are
#: one chunk (the sums the same as the whole Jacobian's), a 10^7-sample record about 50.
CHUNK_BYTES = 1 << 27


#: ... and on a cluster, 32 MiB: a worker holds its share of the windows and one chunk's
#: Jacobian at a time (a 10^7-sample record's windows are about 150 chunks then), and
#: many chunks spread evenly over the workers.
CLUSTER_CHUNK_BYTES = 1 << 25


def windows_per_chunk(length: int, n_outputs: int, n_params: int, limit: int | None = None) -> int:
    """How many windows of ``length`` samples a chunk holds within ``limit`` bytes of
    Jacobian (`CHUNK_BYTES` by default)."""
    per_window = 8.0 * length * n_outputs * max(n_params, 1)
    return max(1, int((CHUNK_BYTES if limit is None else limit) // per_window))


def chunk_windows(win: Windows, per_chunk: int) -> list[Windows]:
    """``win`` cut into chunks of at most ``per_chunk`` windows, in order."""
    B = len(win.x0)
    return [
        Windows(
            win.x0[a : a + per_chunk], win.u[a : a + per_chunk], win.y[a : a + per_chunk], win.burn
        )
        for a in range(0, B, per_chunk)
    ]


def chunk_sums(
    form: Any, theta: np.ndarray, win: Windows, bound: Any, jac: bool, above: float | None = None
) -> tuple[float, np.ndarray | None, np.ndarray | None]:
    """``(r'r, J'J, J'r)`` of one chunk's windows (`residual_sums`); without ``jac``,
    ``(r'r, None, None)``; ``(inf, None, None)`` once ``r'r`` is known to pass ``above``
    (`window_residuals`)."""
    out = window_residuals(form, theta, win, bound, jac, above)
    return (np.inf, None, None) if out is None else residual_sums(*out)


def _on_worker(fn: Any, *args: Any) -> Any:
    """``fn(*args)`` on a Dask worker, the compiled kernel's threads first cut to the
    worker's own: Numba starts as many as the machine has cores in every worker process,
    so two one-thread workers on two cores ran four. Threads change no arithmetic (each
    window is one thread's, and the sums run under `one_blas_thread`, as in the fit)."""
    if active_kernel() == "numba":  # (loading it sets how its threads wait, first)
        import numba
        from distributed import get_worker

        try:
            want = int(get_worker().nthreads)
        except (ValueError, AttributeError):  # not on a worker after all
            want = None
        if want is not None:
            numba.set_num_threads(max(1, min(want, numba.config.NUMBA_NUM_THREADS)))
    with one_blas_thread():
        return fn(*args)


def _add(a: tuple, b: tuple) -> tuple:
    if a[1] is None:
        return a[0] + b[0], None, None
    return a[0] + b[0], a[1] + b[1], a[2] + b[2]


class WindowSums:
    """``(r'r, J'J, J'r)`` of a stage's windows at any ``theta``, chunk by chunk.

    Parameters
    ----------
    form : structure
        What the windows simulate (`StateSpaceStructure`, `LaggedStructure`, ...).
    win : Windows
        The stage's windows.
    bound : float or array
        The state clip of every simulation.
    client : dask.distributed.Client, optional
        Where the chunks run; None runs them in this process.

    Examples
    --------
    >>> from taylorid import MonomialLibrary
    >>> from taylorid.dynamics import Record, StateSpaceStructure, make_windows, window_residuals
    >>> lib = MonomialLibrary((1, 2)).build(3)  # over [x1, x2, u]
    >>> F, G = np.zeros((2, lib.n_output_features_)), np.zeros((1, lib.n_output_features_))
    >>> form = StateSpaceStructure(2, 1, 1, lib, lib, F, G, F == 0, G == 0)
    >>> rng = np.random.default_rng(0)
    >>> u, y, x = rng.normal(size=(500, 1)), rng.normal(size=(500, 1)), rng.normal(size=(500, 2))
    >>> win = make_windows([Record(u=u, y=y, x=x)], 40, 5)
    >>> theta = 0.01 * rng.normal(size=form.n_params)
    >>> sums = WindowSums(form, win, np.inf)
    >>> rr, H, g = sums(theta, True)
    >>> r, J = window_residuals(form, theta, win, np.inf, True)
    >>> bool(np.allclose(H, J.T @ J) and np.allclose(g, J.T @ r) and np.isclose(rr, r @ r))
    True
    """

    def __init__(self, form: Any, win: Windows, bound: Any, client: Any = None) -> None:
        self.form, self.bound, self.client = form, bound, client
        self.n_windows = len(win.x0)
        self.n_residuals = win.n_residuals
        B, W, p = win.y.shape
        if client is None:
            self._chunks: list[Any] = chunk_windows(win, windows_per_chunk(W, p, form.n_params))
        else:  # small chunks, at least two per worker, scattered once
            workers = max(len(client.scheduler_info().get("workers", {})), 1)
            per = min(
                windows_per_chunk(W, p, form.n_params, CLUSTER_CHUNK_BYTES),
                max(1, -(-B // (2 * workers))),
            )
            self._chunks = client.scatter(chunk_windows(win, per))
        self.n_chunks = len(self._chunks)

    def __call__(
        self, theta: np.ndarray, jac: bool, above: float | None = None
    ) -> tuple[float, np.ndarray | None, np.ndarray | None]:
        """``(r'r, J'J, J'r)`` at ``theta``; without ``jac``, ``(r'r, None, None)``.

        With ``above``, the simulation may stop as soon as ``r'r`` is known to pass
        it, and the answer is then ``(inf, None, None)``: a trial that Levenberg-Marquardt
        rejects, found out after the windows that show it (in this process; on a
        cluster every chunk runs whole, at once).
        """
        form, bound = self.form, self.bound
        if self.client is None:
            acc = None
            for c in self._chunks:
                # what the chunks before left of the threshold
                left = None if above is None else above - (0.0 if acc is None else acc[0])
                s = chunk_sums(form, theta, c, bound, jac, left)
                if left is not None and not s[0] < np.inf:  # stopped, or diverged
                    return np.inf, None, None
                acc = s if acc is None else _add(acc, s)
            return acc
        submit = self.client.submit
        level = [
            submit(_on_worker, chunk_sums, form, theta, c, bound, jac, pure=False)
            for c in self._chunks
        ]
        while len(level) > 1:  # a binary tree of additions, on the workers
            nxt = [
                submit(_add, level[i], level[i + 1], pure=False)
                for i in range(0, len(level) - 1, 2)
            ]
            if len(level) % 2:
                nxt.append(level[-1])
            level = nxt
        return level[0].result()

    def refresh(self, theta: np.ndarray) -> None:
        """Re-estimate every window's initial state with the model ``theta``
        (`refresh_initial_states`), where the chunks are."""
        if self.client is None:
            self._chunks = [
                refresh_initial_states(self.form, theta, c, self.bound) for c in self._chunks
            ]
        else:
            self._chunks = [
                self.client.submit(
                    _on_worker, refresh_initial_states, self.form, theta, c, self.bound, pure=False
                )
                for c in self._chunks
            ]

    def states(self) -> np.ndarray | None:
        """The windows' initial states, in order; None where they are on a cluster."""
        if self.client is not None:
            return None
        return np.concatenate([c.x0 for c in self._chunks])

    def mse(self, theta: np.ndarray) -> float:
        """Mean squared error of the windows after their burn-in."""
        return self(theta, False)[0] / self.n_residuals


def _holds_dask(a: Any) -> bool:
    """A Dask collection, or a list or tuple holding one (several records)."""
    return any(map(_holds_dask, a)) if isinstance(a, list | tuple) else is_dask(a)


def dask_client(*data: Any) -> Any:
    """The ``dask.distributed`` client the windows run on: the active one when any of
    ``data`` is a Dask collection (an array, a dataframe, or a list holding one), as the
    least-squares path reduces Dask arrays on the active scheduler; None (this process)
    otherwise, or when no distributed client is active (a local Dask scheduler runs in
    this process anyway)."""
    if not any(map(_holds_dask, data)):
        return None
    try:
        from distributed import get_client
    except ImportError:
        return None
    try:
        return get_client()
    except ValueError:  # no client: the threaded or synchronous scheduler
        return None


def run_location(client: Any) -> str:
    """Where the windows' sums run, for the diagnostics: ``"this process"`` or the Dask
    scheduler's address with its number of workers."""
    if client is None:
        return "this process"
    info = client.scheduler_info()
    return f"Dask scheduler {info.get('address', '?')} ({len(info.get('workers', {}))} workers)"
