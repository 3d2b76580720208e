"""Compiling the kernels ahead of the first fit: `compile_kernels` and ``taylorid compile``."""

import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

from taylorid import TaylorIOModel, compile_kernels
from taylorid.dynamics import simulate_windows
from taylorid.dynamics._compile import KERNELS, _state_space

numba = pytest.importorskip("numba", reason="the compiled kernels need numba (taylorid[fast])")


def _signatures() -> dict[str, int]:
    """How many argument types each compiled kernel has been compiled for."""
    from taylorid.basis import _kernel as basis
    from taylorid.simulation import _kernels_numba as kernels

    out = {
        name: len(f.signatures)
        for name, f in vars(kernels).items()
        if isinstance(f, numba.core.registry.CPUDispatcher)
    }
    out["monomial basis"] = len(basis.compiled().signatures)
    return out


def test_a_fit_after_compile_kernels_compiles_nothing_new(duffing_record):
    """Every kernel a fit calls was compiled for the argument types the fit gives it: the
    state programs in discrete and continuous time with branches of both kinds and a
    hysteresis state, the lagged form with branches, the basis, the recursions."""
    seconds = compile_kernels()
    assert sorted(seconds) == sorted(KERNELS)
    before = _signatures()
    assert before["_run_discrete"] == before["_run_continuous"] == before["_run_lagged"] == 1
    u, y = duffing_record
    u, y, ys = u[:800], y[:800], np.column_stack([y[:800], y[1:801]])  # y[k+1]: 0.8 x1 + 0.3 x2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        kw = {"max_iter": 2, "prune": False}
        TaylorIOModel(n_states=2, branches=("tanh", "softplus"), hysteresis=True, **kw).fit(u, y)
        TaylorIOModel(n_states=2, **kw).fit(u, ys)
        TaylorIOModel(structure="lagged", lags=(2, 2), branches=("tanh",), **kw).fit(u, y)
        TaylorIOModel(n_states=2, time="continuous", **kw).fit(u, y, dt=1.0)
    form, theta = _state_space(False)  # a bound per state: a read-only broadcast
    x0, win = np.zeros((3, form.n)), np.zeros((3, 20, form.m))
    simulate_windows(form, theta, x0, win, sensitivities=True, bound=np.full(form.n, 10.0))
    assert _signatures() == before


@pytest.mark.parametrize("jobs", [0, -1, 1.5, True, "2"])
def test_compile_kernels_refuses_a_bad_number_of_jobs(jobs):
    with pytest.raises(ValueError, match="jobs must be a positive integer"):
        compile_kernels(jobs=jobs)


def test_compile_kernels_in_two_processes_fills_the_cache_this_process_loads():
    told = []
    seconds = compile_kernels(jobs=2, progress=lambda name, sec: told.append(name))
    assert sorted(told) == sorted(seconds) == sorted(KERNELS)  # each told once, from its job


def _cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "taylorid.cli", "compile", *args],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=600,
    )


def test_the_command_compiles_every_kernel_and_says_where_the_cache_is():
    out = _cli("--jobs", "1")
    assert out.returncode == 0, out.stderr
    assert f"{len(KERNELS)} kernels compiled or loaded, in 1 process; Numba's cache:" in out.stdout
    for name in KERNELS:
        assert f"{name}: ready (" in out.stderr


def test_the_command_refuses_a_negative_number_of_jobs_in_one_line():
    out = _cli("--jobs", "-2")
    assert out.returncode == 2
    assert (
        out.stderr.strip() == "error: --jobs takes a number of processes (0: one a core), got -2."
    )


def test_the_command_says_there_is_nothing_to_compile_on_the_numpy_path():
    out = _cli(env={"TAYLORID_KERNEL": "numpy"})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == (
        "TAYLORID_KERNEL=numpy: the NumPy path runs, and needs no compiling"
    )
