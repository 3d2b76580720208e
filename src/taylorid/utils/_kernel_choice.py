"""Which kernels run: the compiled (Numba) ones where installed, or the NumPy paths.

One choice serves every compiled kernel of the package (the basis evaluation and the
simulation windows): ``TAYLORID_KERNEL`` in the environment (``auto``, ``numba`` or
``numpy``), or `use_kernel` for a block of code.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["KERNELS", "kernel_choice", "use_kernel"]

#: The kernels one can ask for: ``"auto"`` (Numba where installed), ``"numba"``, ``"numpy"``.
KERNELS = ("auto", "numba", "numpy")

_state: dict[str, str | None] = {"choice": None}


def kernel_choice() -> str:
    """The kernel asked for now: `use_kernel`'s, else ``TAYLORID_KERNEL``'s, else ``auto``."""
    choice = _state["choice"] or os.environ.get("TAYLORID_KERNEL", "auto").strip().lower()
    if choice not in KERNELS:
        raise ValueError(f"TAYLORID_KERNEL must be one of {', '.join(KERNELS)}, got {choice!r}.")
    return choice


@contextmanager
def use_kernel(name: str) -> Iterator[None]:
    """Run the enclosed code with kernel ``name`` (``"auto"``, ``"numba"`` or ``"numpy"``)."""
    if name not in KERNELS:
        raise ValueError(f"kernel must be one of {', '.join(KERNELS)}, got {name!r}.")
    before = _state["choice"]
    _state["choice"] = name
    try:
        yield
    finally:
        _state["choice"] = before
