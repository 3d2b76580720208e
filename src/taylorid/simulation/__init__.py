"""The simulation engine: records, integrators, simulation windows and their compiled kernels.

`Record` is one experiment's data and `Simulation` every simulation's result.
`simulate_model` and `simulate_ode` integrate measured-state models (bounded, RK4 or
`scipy.integrate.solve_ivp`); `simulate_windows` runs any structure over a batch of
windows with exact forward sensitivities, compiled by Numba where a structure names
a kernel (`use_kernel`), with a NumPy fallback; `WindowSums` reduces their
Gauss-Newton sums in process or on a Dask cluster. `LinearStateSpace` and the Kalman
smoother are the linear recursion every start uses.
"""

from ._integrate import (
    clip_states,
    input_function,
    rk4_sensitivity_step,
    simulate_model,
    simulate_ode,
    substep_inputs,
)
from ._kernels import KERNELS, active_kernel, kernel_applies, use_kernel
from ._linear import LinearStateSpace, StabilityWarning, d2c, kalman_smoother, stabilise
from ._record import IOSimulation, Record, Simulation, SimulationResult, as_records, check_dt
from ._windows import (
    Windows,
    make_windows,
    refresh_initial_states,
    simulate_windows,
    window_mse,
    window_residuals,
)

__all__ = [
    "KERNELS",
    "IOSimulation",
    "LinearStateSpace",
    "Record",
    "Simulation",
    "SimulationResult",
    "StabilityWarning",
    "Windows",
    "active_kernel",
    "as_records",
    "check_dt",
    "clip_states",
    "d2c",
    "input_function",
    "kalman_smoother",
    "kernel_applies",
    "make_windows",
    "refresh_initial_states",
    "rk4_sensitivity_step",
    "simulate_model",
    "simulate_ode",
    "simulate_windows",
    "stabilise",
    "substep_inputs",
    "use_kernel",
    "window_mse",
    "window_residuals",
]
