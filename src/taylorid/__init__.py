"""taylorid: nonlinear state-space identification with multivariable Taylor polynomials.

The model is ``x' = f(x, u)``, ``y = g(x, u)`` where every ``f_i`` and ``g_j``
is a polynomial in the states and inputs (plus optional named extra terms),
fitted by linear algebra from samples of states, inputs and derivatives.
"""

from __future__ import annotations

from . import derivatives, metrics, sampling
from ._version import __version__
from .basis import MonomialLibrary, Term, n_features
from .derivatives import FiniteDifference, SavitzkyGolay, SmoothingSpline, get_differentiator
from .exceptions import (
    DataError,
    IllConditionedWarning,
    ModelFileError,
    NotFittedError,
    SamplingWarning,
    SimulationWarning,
    SingularMatrixError,
)
from .iomodel import TaylorIOModel
from .model import TaylorModel, ValidationReport
from .persistence import load_model, save_model
from .records import IOSimulation
from .simulation import SimulationResult
from .solvers import STLSQ, ExactSolver, LeastSquares, Ridge, get_solver

__all__ = [
    "STLSQ",
    "DataError",
    "ExactSolver",
    "FiniteDifference",
    "IOSimulation",
    "IllConditionedWarning",
    "LeastSquares",
    "ModelFileError",
    "MonomialLibrary",
    "NotFittedError",
    "Ridge",
    "SamplingWarning",
    "SavitzkyGolay",
    "SimulationResult",
    "SimulationWarning",
    "SingularMatrixError",
    "SmoothingSpline",
    "TaylorIOModel",
    "TaylorModel",
    "Term",
    "ValidationReport",
    "__version__",
    "derivatives",
    "get_differentiator",
    "get_solver",
    "load_model",
    "metrics",
    "n_features",
    "sampling",
    "save_model",
]
