"""Dynamics: the fitted system, what it holds and how it is written, run and printed.

`TaylorSystem` is what both estimators produce (``system_``) and what simulation,
linearisation, validation, reports, export and files take. It holds its `Scaling` and
its initial-state estimator (`WindowEstimator`), so it starts itself from measured
samples, and it is read back from its own `to_dict` when it is built. Its equations are
a `Structure` (`taylorid.structures`); it runs on the engine of `taylorid.simulation`.
The names of those two packages are importable from here too, where they were before.
"""

from ..simulation._integrate import simulate_model, simulate_ode
from ..simulation._linear import LinearStateSpace, StabilityWarning, d2c, kalman_smoother, stabilise
from ..simulation._record import (
    IOSimulation,
    Record,
    Simulation,
    SimulationResult,
    as_records,
    check_dt,
)
from ..simulation._windows import (
    Windows,
    make_windows,
    refresh_initial_states,
    simulate_windows,
    window_mse,
    window_residuals,
)
from ..structures import (
    BranchedLaggedStructure,
    BranchedStructure,
    HystereticStructure,
    LaggedStructure,
    StateSpaceStructure,
    Structure,
    add_branches,
    add_hysteresis,
)
from ._compile import compile_kernels
from ._initial import WindowEstimator
from ._scaling import Scaling
from ._system import Linearization, TaylorSystem

__all__ = [
    "BranchedLaggedStructure",
    "BranchedStructure",
    "HystereticStructure",
    "IOSimulation",
    "LaggedStructure",
    "LinearStateSpace",
    "Linearization",
    "Record",
    "Scaling",
    "Simulation",
    "SimulationResult",
    "StabilityWarning",
    "StateSpaceStructure",
    "Structure",
    "TaylorSystem",
    "WindowEstimator",
    "Windows",
    "add_branches",
    "add_hysteresis",
    "as_records",
    "check_dt",
    "compile_kernels",
    "d2c",
    "kalman_smoother",
    "make_windows",
    "refresh_initial_states",
    "simulate_model",
    "simulate_ode",
    "simulate_windows",
    "stabilise",
    "window_mse",
    "window_residuals",
]
