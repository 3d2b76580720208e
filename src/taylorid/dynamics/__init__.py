"""Dynamics: the fitted system, its structures, records, simulation and simulation windows.

`TaylorSystem` is what both estimators produce (``system_``) and what simulation,
linearisation, validation, reports, export and files take. Its equations are a
`Structure`: `StateSpaceStructure` (states, latent or measured), `BranchedStructure`
(with branches on learned directions beside the Taylor terms), `HystereticStructure`
(with a Bouc-Wen hysteresis state too), `LaggedStructure` (the lagged-output form) or
`BranchedLaggedStructure` (that form with branches).
`Record` is one experiment's data, `Simulation` every simulation's result.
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
    "Simulation",
    "SimulationResult",
    "StabilityWarning",
    "StateSpaceStructure",
    "Structure",
    "TaylorSystem",
    "Windows",
    "add_branches",
    "add_hysteresis",
    "as_records",
    "check_dt",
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
