"""The compiled basis kernel: every monomial of a row block in cache, written row by row.

`MonomialLibrary.transform` writes an ``(N, L)`` row-major basis. Its NumPy path builds
each degree's block as a few contiguous multiplies on a transposed scratch of 1,024
rows, then copies the scratch into the output transposed: at 6 variables and degrees
(1, 3), 3.3 to 4.5 times one NumPy multiply of the output's size, though it reads 6
columns where the multiply reads two full arrays. `monomial_rows` takes ``B`` rows at a
time: their ``z`` transposed into a small scratch, then every monomial of the full list
(all degrees up to the highest, each one parent monomial times one variable,
`_recursion_plan`) as a contiguous, vectorised multiply over the ``B`` rows, then each
row's library columns written contiguously into the output. The scratch (``F x B``
doubles, 43 KB at ``F = 84``, ``B = 64``) stays in the L1/L2 cache, so the output is
written once, in order, and nothing else goes to memory.

Numba is optional (the ``fast`` extra); without it, or with ``TAYLORID_KERNEL=numpy``,
`compiled` is None and the library takes its NumPy path, which gives the same numbers:
both compute each monomial as the same product of its parent and one variable.
"""

from __future__ import annotations

from typing import Any

from ..utils._kernel_choice import kernel_choice

__all__ = ["BLOCK_ROWS", "compiled"]

#: Rows per block of the compiled kernel (the fastest of 32 to 256 here; see the module).
BLOCK_ROWS = 64

_state: dict[str, Any] = {"tried": False, "kernel": None}


def _build() -> Any:
    import numba as nb
    import numpy as np

    @nb.njit(cache=True, nogil=True)
    def monomial_rows(z, par, var, select, out, block):  # pragma: no cover (compiled)
        n, p = z.shape
        F = par.shape[0]
        L = select.shape[0]
        T = np.empty((F, block))
        Z = np.empty((p, block))
        for r0 in range(0, n, block):
            m = min(block, n - r0)
            for r in range(m):
                for i in range(p):
                    Z[i, r] = z[r0 + r, i]
            for r in range(m):
                T[0, r] = 1.0
            for j in range(1, F):
                pj, vj = par[j], var[j]
                for r in range(m):
                    T[j, r] = T[pj, r] * Z[vj, r]
            for r in range(m):
                for c in range(L):
                    out[r0 + r, c] = T[select[c], r]

    return monomial_rows


def compiled() -> Any:
    """The compiled kernel (built on first use), or None: Numba absent, or the NumPy path
    asked for (``TAYLORID_KERNEL=numpy``, `use_kernel("numpy")`)."""
    choice = kernel_choice()
    if choice == "numpy":
        return None
    if not _state["tried"]:
        _state["tried"] = True
        try:
            _state["kernel"] = _build()
        except ImportError:
            _state["kernel"] = None
    if _state["kernel"] is None and choice == "numba":
        raise ImportError(
            "TAYLORID_KERNEL=numba, but numba is not installed: pip install 'taylorid[fast]'."
        )
    return _state["kernel"]
