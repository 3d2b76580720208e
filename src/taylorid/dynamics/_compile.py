"""The compiled kernels, compiled ahead of their first use (`compile_kernels`).

Numba compiles a kernel on its first call and keeps the machine code in its cache on
disk (``cache=True``), so only the first fit after an install pays for it: about 35 s
for each of the state programs (discrete and continuous time) and less for the others,
while the fit itself may take a few seconds. `compile_kernels` (``taylorid compile``,
which ``make`` runs after installing) makes those first calls now, on tiny problems of
every structure that has a kernel, so that the first fit loads the kernels from the
cache instead. Each kernel runs with the argument types a fit gives it; a fit
afterwards compiles nothing new (``tests/test_compile.py``).

With ``jobs`` above 1, the kernels compile in that many processes at once (each writes
its own entries of the cache), and this process then loads them all.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..basis import MonomialLibrary
from ..basis._library import KERNEL_ROWS
from ..simulation._kernels import active_kernel, lti_recursion, use_kernel
from ..simulation._windows import simulate_windows
from ..structures import LaggedStructure, StateSpaceStructure, add_branches, add_hysteresis, loop

__all__ = ["KERNELS", "compile_kernels"]


def _state_space(continuous: bool) -> tuple[Any, np.ndarray]:
    """A 2-state cubic over ``[x1, x2, u]`` (coefficients 0.01) in discrete or continuous
    time, the structure every state-form kernel call starts from."""
    lib = MonomialLibrary((1, 2, 3)).build(3)
    F = np.zeros((2, lib.n_output_features_))
    G = np.zeros((1, lib.n_output_features_))
    form = StateSpaceStructure(
        2, 1, 1, lib, lib, F, G, F == 0, G == 0, continuous=continuous, dt=0.1, substeps=2
    )
    return form, np.full(form.n_params, 0.01)


def _passes(form: Any, theta: np.ndarray) -> None:
    """One pass with sensitivities (and the initial state's) and one without, states kept."""
    rng = np.random.default_rng(0)
    x0, u = 0.1 * rng.normal(size=(2, form.n)), rng.normal(size=(2, 8, form.m))
    simulate_windows(form, theta, x0, u, sensitivities=True, wrt_x0=True, jac_from=2)
    simulate_windows(form, theta, x0, u, states=True, bound=10.0)


def _state(continuous: bool) -> None:
    form, theta = _state_space(continuous)
    _passes(form, theta)
    V = np.eye(3)[:, :2]
    branched, btheta = add_branches(form, theta, ("tanh", "softplus"), V)
    _passes(branched, btheta)
    _passes(*add_hysteresis(branched, btheta, np.array([1.0, 0.0, 0.0]), 0.01))


def _lagged() -> None:
    lib = MonomialLibrary((1, 2, 3)).build(3)  # y[k-1], y[k-2], u[k]
    Theta = np.zeros((1, lib.n_output_features_))
    form = LaggedStructure(2, 1, 1, 1, lib, Theta, Theta == 0, feedthrough=True)
    theta = np.full(form.n_params, 0.01)
    _passes(form, theta)
    _passes(*add_branches(form, theta, ("tanh", "softplus"), np.eye(3)[:, :2]))


def _recursions() -> None:
    lti_recursion(0.5 * np.eye(2), np.ones((4, 2)), np.zeros(2))  # vectors run as (K, n, 1)
    loop(np.linspace(-1.0, 1.0, 5), 0.5, 0.25, False)


def _basis() -> None:
    z = np.ones((KERNEL_ROWS, 3))
    MonomialLibrary((1, 2, 3)).fit(z).transform(z)


#: Each kernel by name, with the call that compiles it (or loads it from the cache).
KERNELS: dict[str, Callable[[], None]] = {
    "state space, discrete time": lambda: _state(False),
    "state space, continuous time": lambda: _state(True),
    "lagged form": _lagged,
    "linear recursion and hysteresis loop": _recursions,
    "monomial basis": _basis,
}


def _one(name: str) -> float:
    """Compile kernel ``name`` here; its seconds."""
    t0 = time.perf_counter()
    with use_kernel("numba"):
        KERNELS[name]()
    return time.perf_counter() - t0


def compile_kernels(
    jobs: int = 1, progress: Callable[[str, float], None] | None = None
) -> dict[str, float]:
    """Compile every Numba kernel now (or load it from the cache), not in the first fit.

    Parameters
    ----------
    jobs : int, default 1
        Processes that compile at once (each kernel is one job, so at most as many as
        there are kernels); 1 compiles here.
    progress : callable, optional
        Called as ``progress(name, seconds)`` when each kernel is ready.

    Returns
    -------
    dict
        Seconds per kernel, by name (`KERNELS`); in this process, its loading time after
        the jobs. Empty where Numba is not installed (the NumPy path compiles nothing).

    Raises
    ------
    ValueError
        If ``jobs`` is not a positive integer.

    Examples
    --------
    >>> from taylorid import compile_kernels
    >>> seconds = compile_kernels()  # about 90 s on first use; then loaded from the cache
    >>> isinstance(seconds, dict)
    True
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int | np.integer) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}.")
    if active_kernel() != "numba":
        return {}
    names = list(KERNELS)
    jobs = min(int(jobs), len(names))  # one kernel a process at most
    if jobs > 1:  # compile in other processes, fill the cache, then load it here
        context = multiprocessing.get_context("spawn")  # a clean interpreter for each
        with concurrent.futures.ProcessPoolExecutor(jobs, mp_context=context) as pool:
            futures = {pool.submit(_one, name): name for name in names}
            for done in concurrent.futures.as_completed(futures):
                if progress is not None:
                    progress(futures[done], done.result())
    seconds = {}
    for name in names:
        seconds[name] = _one(name)
        if progress is not None and jobs == 1:
            progress(name, seconds[name])
    return seconds
