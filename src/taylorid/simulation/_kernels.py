"""The compiled step kernel: whole windows of a state-space structure in one call.

`simulate_windows` spends, in NumPy, about ten array calls per time step on a
batch of windows: for the short windows and small batches of a simulation-error
fit, call overhead rather than arithmetic. `run_windows` does the same work (the
Taylor bases and their Jacobians, the output and its sensitivity, the state
update with its sensitivity, RK4 substeps in continuous time, the state clip)
as one Numba-compiled loop, with the windows spread over the cores.

A structure says which compiled program runs it (its ``kernel()``: ``"state"`` for a
state space over monomial bases, with ``tanh`` branches and a hysteresis state if
any; ``"lagged"`` for the lagged form over monomials) and gives that program's
arguments (``kernel_arguments``); one whose ``kernel()`` is None, as a structure with
extra terms or a user's own, takes the NumPy path. Numba
is optional (the ``fast`` extra): without it, or with ``TAYLORID_KERNEL=numpy``
in the environment, or under `use_kernel("numpy")`, the NumPy path runs. The
two give the same outputs and Jacobians to rounding (``tests/test_kernels.py``).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..utils._kernel_choice import KERNELS, kernel_choice, use_kernel
from ..utils._progress import say

#: The branch kinds the compiled kernels evaluate, by their index there
#: (`taylorid.simulation._kernels_numba._activation`); a structure with any other runs in
#: NumPy.
COMPILED_KINDS = ("tanh", "softplus")
#: The kernels' branch kinds where a structure has no branches.
NO_KINDS = np.zeros(0, dtype=np.int64)

__all__ = [
    "COMPILED_KINDS",
    "KERNELS",
    "NO_KINDS",
    "active_kernel",
    "hysteresis_loop",
    "kernel_applies",
    "kernel_threads",
    "lti_recursion",
    "run_windows",
    "use_kernel",
]

#: How Numba's OpenMP threads wait between parallel window passes, set before the OpenMP
#: runtime loads unless the user set it. libgomp's default is to spin, and its spinning
#: threads take the two cores OpenBLAS needs next for the Gram product ``J'J`` (27 ms
#: instead of 13 for Silverbox's short windows) and slow the next pass too: Silverbox's
#: whole fit took 53 s spinning, 37 s waiting passively, with the same figures (threads
#: change no arithmetic here). Where another library loaded the OpenMP runtime first, its
#: setting stands.
OMP_WAIT = ("OMP_WAIT_POLICY", "PASSIVE")

_state: dict[str, Any] = {
    "compiled": None,
    "lti": None,
    "loop": None,
    "tried": False,
}


def _compiled() -> Any:
    """The compiled kernel, built on first use; None where Numba is not installed."""
    if not _state["tried"]:
        _state["tried"] = True
        os.environ.setdefault(*OMP_WAIT)  # before Numba's first parallel pass loads OpenMP
        try:
            from ._kernels_numba import build, build_lti
        except ImportError:  # numba absent: the NumPy path
            _state["compiled"] = None
        else:
            say("compiling", kernels="simulation kernels")
            _state["compiled"], (_state["lti"], _state["loop"]) = build(), build_lti()
    return _state["compiled"]


def active_kernel() -> str:
    """``"numba"`` or ``"numpy"``: what `simulate_windows` runs now for a kernel structure."""
    choice = kernel_choice()
    if choice == "numpy":
        return "numpy"
    if _compiled() is None:
        if choice == "numba":
            raise ImportError(
                "TAYLORID_KERNEL=numba, but numba is not installed: pip install 'taylorid[fast]'."
            )
        return "numpy"
    return "numba"


def kernel_threads() -> int:
    """How many threads the compiled kernel spreads a pass's windows over (1 without it)."""
    if active_kernel() != "numba":
        return 1
    import numba

    return int(numba.get_num_threads())


#: The compiled programs, by the name a structure's ``kernel()`` gives.
PROGRAMS = {"state": 0, "lagged": 1}


def kernel_applies(form: Any) -> bool:
    """Whether the compiled kernel can run ``form``: its ``kernel()`` names a program."""
    return form.kernel() in PROGRAMS


def run_windows(
    form: Any,
    F: np.ndarray,
    G: np.ndarray,
    x0: np.ndarray,
    u: np.ndarray,
    S0: np.ndarray | None,
    param_jac: bool,
    lim: np.ndarray,
    states: bool,
    first: int = 0,
    into: tuple[np.ndarray, np.ndarray | None] | None = None,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Outputs (B, W, p), their Jacobian (B, W - first, p, P) or None (its rows from sample
    ``first`` on), and the final or all states; ``into`` gives the arrays the outputs and
    the Jacobian are written to (C-contiguous, of those shapes).

    ``S0`` (B, n, P) holds the initial sensitivities (None: no Jacobian);
    ``param_jac`` adds the parameters' own terms to the first ``form.n_params``
    columns. ``F``, ``G`` are the full coefficient matrices (a lagged form's
    ``Theta``, or ``(Theta, W, V, b)`` with branches, twice).
    """
    B, W, _ = u.shape
    n, p = form.n, form.p
    jac = S0 is not None
    P = S0.shape[2] if jac else 1
    out = _outputs(B, W, n, p, P, jac, states, first)
    if into is not None:
        out = (into[0], into[1] if jac else out[1], *out[2:])
    head = (np.ascontiguousarray(x0, dtype=float), np.ascontiguousarray(u, dtype=float),
            np.ascontiguousarray(S0) if jac else np.zeros((B, n, 1)))  # fmt: skip
    flags = (np.ascontiguousarray(lim, dtype=float), jac, bool(param_jac), bool(states),
             int(first))  # fmt: skip
    if not all(a.flags.c_contiguous and a.flags.writeable for a in out):
        raise ValueError("the kernel writes into C-contiguous, writable arrays only (into=).")
    body, extra = form.kernel_arguments(F, G)
    head, body, flags, extra = _canonical((head, body, flags, extra))  # not the outputs
    _compiled()[PROGRAMS[form.kernel()]](*head, *body, *flags, *out, *extra)
    y, dy, X, xf = out
    return y, (dy if jac else None), (X if states else xf)


def _canonical(args: Any) -> Any:
    """Every array among a kernel's arguments (in tuples too) C-contiguous and writable.

    Numba compiles a kernel anew for each combination of argument types, and a read-only
    array (a library's frozen powers, a bound broadcast to the states) is a type of its
    own: one multi-output fit compiled the state kernel twice, 35 s more, and the
    kernels `compile_kernels` compiled ahead did not serve it. A read-only or strided
    array is copied (they are small: powers, bounds, branch tables); the others pass as
    they are.
    """
    if isinstance(args, np.ndarray):
        return np.require(args, requirements=("C", "W", "A"))
    if isinstance(args, tuple):
        return tuple(_canonical(a) for a in args)
    return args


def _outputs(B: int, W: int, n: int, p: int, P: int, jac: bool, states: bool, first: int) -> tuple:
    """A kernel's output arrays: ``y``, ``dy`` (from sample ``first`` on), the states ``X``
    and the final ones ``xf`` (a placeholder for what is not asked)."""
    dy = np.empty((B, W - first, p, P)) if jac else np.empty((1, 1, 1, 1))
    X = np.empty((B, W, n)) if states else np.empty((1, 1, 1))
    return np.empty((B, W, p)), dy, X, np.empty((B, n))


def lti_recursion(M: np.ndarray, drive: np.ndarray, X0: np.ndarray) -> np.ndarray:
    """``X[0] = X0``, ``X[k+1] = M X[k] + drive[k]``: states (K, n) or (K, n, q).

    The recursion of every linear simulation, Kalman filter and smoother pass and of
    the subspace step's output-error regressors; compiled where Numba is, else a
    NumPy loop (the same sums, in the same order).
    """
    drive = np.asarray(drive, dtype=float)
    vector = drive.ndim == 2
    D = drive[:, :, None] if vector else drive
    K, n, q = D.shape
    X = np.empty((K, n, q))
    X[0] = np.asarray(X0, dtype=float).reshape(n, q)
    M = np.ascontiguousarray(M, dtype=float)
    if active_kernel() == "numba" and K > 1:
        _state["lti"](M, np.ascontiguousarray(D), X)
    else:
        for k in range(K - 1):
            X[k + 1] = M @ X[k] + D[k]
    return X[:, :, 0] if vector else X


def hysteresis_loop(
    drive: np.ndarray, beta: float, gamma: float, continuous: bool, dt: float, small: float
) -> np.ndarray | None:
    """The compiled recursion of `taylorid.structures._hysteresis.loop` (the same scalar
    steps), or None where the NumPy path runs: the caller then runs its own loop."""
    if active_kernel() != "numba":
        return None
    drive = np.ascontiguousarray(drive, dtype=float)
    out = np.empty(len(drive))
    _state["loop"](drive, float(beta), float(gamma), bool(continuous), float(dt), small, out)
    return out
