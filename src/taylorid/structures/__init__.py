"""Model structures: the parametrised equations of a `TaylorSystem`, one file per block.

Each structure maps a parameter vector to ``x+ = f(x, u)`` (or ``x' = f``) and
``y = g(x, u)`` with exact one-step Jacobians, and keeps the `Structure` contract:
how it is saved and read back, where its free run starts, which compiled kernel runs
it, and the rows of its equations. The kinds are registered by name
(`register_structure`), as the term kinds are.

- `StateSpaceStructure` (``"state-space"``): Taylor bases over ``[x, u]``;
- `BranchedStructure` (``"branched"``): with branches ``W h(V'[x, u] + b)`` on learned
  directions (friction, saturation);
- `HystereticStructure` (``"hysteretic"``): with a Bouc-Wen hysteresis state too;
- `LaggedStructure` (``"lagged"``): the lagged-output (NARX) form;
- `BranchedLaggedStructure` (``"branched-lagged"``): that form with branches.
"""

from ._base import (
    ATTRIBUTES,
    CONTRACT,
    Structure,
    get_structure,
    register_structure,
    structure_kinds,
    unregister_structure,
)
from ._branches import (
    BRANCH_KINDS,
    START_WEIGHT,
    BranchedLaggedStructure,
    BranchedStructure,
    add_branches,
    branch_shape,
    check_branch_kinds,
    read_branches,
)
from ._hysteresis import (
    START_SHAPE,
    HystereticStructure,
    add_hysteresis,
    hysteresis_trajectory,
    loop,
    read_hysteresis,
    shape_parameters,
    with_hysteresis,
)
from ._lagged import LaggedStructure
from ._state_space import StateSpaceStructure

__all__ = [
    "ATTRIBUTES",
    "BRANCH_KINDS",
    "CONTRACT",
    "START_SHAPE",
    "START_WEIGHT",
    "BranchedLaggedStructure",
    "BranchedStructure",
    "HystereticStructure",
    "LaggedStructure",
    "StateSpaceStructure",
    "Structure",
    "add_branches",
    "add_hysteresis",
    "branch_shape",
    "check_branch_kinds",
    "get_structure",
    "hysteresis_trajectory",
    "loop",
    "read_branches",
    "read_hysteresis",
    "register_structure",
    "shape_parameters",
    "structure_kinds",
    "unregister_structure",
    "with_hysteresis",
]
