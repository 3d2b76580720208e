"""The names of a `TaylorSystem`'s parameters: which equation and term each entry of
``theta`` is, for standard errors and tables (`parameter_names`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._equations import branch_variables, column_names, equation_lines

__all__ = ["parameter_names"]


def parameter_names(system: Any) -> list[tuple[str, str]]:
    """``(equation, term)`` of each entry of ``system.theta``, in its order.

    Found by moving one parameter at a time and seeing which coefficient of the
    equations moves (every coefficient row is linear in its own parameters). A
    parameter inside a branch's argument moves no coefficient row: it is named
    ``("branches", "parameter k")``.
    """
    structure, theta = system.structure, np.asarray(system.theta, dtype=float)
    rows = equation_lines(system)
    names = [column_names(system, lib) for _, _, lib, _ in rows]
    base = [c.copy() for _, c, _, _ in structure.equation_rows(theta)]
    out = []
    for k in range(len(theta)):
        moved = theta.copy()
        moved[k] += 1.0 + abs(theta[k])
        found = ("branches", f"parameter {k + 1}")
        for r, (_, coef, _, _) in enumerate(structure.equation_rows(moved)):
            changed = np.flatnonzero(coef != base[r])
            if changed.size == 1:
                found = (rows[r][0], names[r][int(changed[0])])
                break
        out.append(found)
    return _branch_parameters(system, out)


def _branch_parameters(system: Any, out: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """The branches' directions ``V (nz, r)`` and offsets ``b (r)`` named by branch and variable,
    where the parameters no coefficient row holds are exactly those."""
    loose = [k for k, (eq, _) in enumerate(out) if eq == "branches"]
    r = int(getattr(system.structure, "r", 0) or 0)
    zs = branch_variables(system)
    if not r or len(loose) != (len(zs) + 1) * r:
        return out
    names = [(f"h{j + 1}", f"direction of {z}") for z in zs for j in range(r)]
    names += [(f"h{j + 1}", "offset") for j in range(r)]
    for k, name in zip(loose, names, strict=True):
        out[k] = name
    return out
