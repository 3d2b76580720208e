"""Solvers: block least squares and its relatives, streaming reductions, FROLS and
Levenberg-Marquardt.

The linear solvers are registered by name (`get_solver`, `register_solver`); every one
takes a block source (`streaming`), so in-memory, re-read and Dask data share one path.
"""

from . import streaming
from ._fitting import FittedEquations, solve_equations
from ._frols import frols
from ._lm import Trace, levenberg_marquardt, levenberg_marquardt_sums
from ._solvers import (
    STLSQ,
    ExactSolver,
    LeastSquares,
    Ridge,
    Solver,
    get_solver,
    list_solvers,
    register_solver,
)

__all__ = [
    "STLSQ",
    "ExactSolver",
    "FittedEquations",
    "LeastSquares",
    "Ridge",
    "Solver",
    "Trace",
    "frols",
    "get_solver",
    "levenberg_marquardt",
    "levenberg_marquardt_sums",
    "list_solvers",
    "register_solver",
    "solve_equations",
    "streaming",
]
