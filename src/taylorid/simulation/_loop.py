"""The hysteresis loop's scalar recursion: one source, run by Python and compiled by Numba.

`taylorid.dynamics._hysteresis.loop` runs `loop_steps` as Python (on a list, which
indexes fast) where Numba is absent; `taylorid.dynamics._kernels_numba` compiles the
same function. So the two are one text, and their steps agree to the bit.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["loop_steps"]


def loop_steps(
    drive: Any, beta: float, gamma: float, continuous: bool, dt: float, small: float, out: Any
) -> None:
    """``out[k]`` the hysteresis ``z`` before sample ``k`` of ``drive``, from ``z = 0``:
    the exact step of the loop per sample (discrete time; the series below ``small``) or
    Euler's over ``dt`` (continuous), ``inf`` from where Euler's step diverges."""
    z = 0.0
    K = len(drive)
    for k in range(K):
        out[k] = z
        v = drive[k]
        a = beta * abs(v) + (gamma * v if z > 0 else -gamma * v if z < 0 else 0.0)
        e = v - a * z
        if continuous:
            z += dt * e
        elif abs(a) < small:
            z += (1.0 - a / 2.0 + a * a / 6.0) * e
        else:  # a >= 0: beta > |gamma| (`shape_parameters`)
            z += -math.expm1(-a) / a * e
        if not math.isfinite(z):  # Euler's step diverging: the rest of it too
            for j in range(k + 1, K):
                out[j] = math.inf
            break
