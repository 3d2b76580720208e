"""taylorid: nonlinear state-space identification with multivariable Taylor polynomials.

The model is ``x' = f(x, u)``, ``y = g(x, u)`` where every ``f_i`` and ``g_j``
is a polynomial in the states and inputs (plus optional named extra terms),
fitted by linear algebra from samples of states, inputs and derivatives.
"""

from __future__ import annotations

from . import differentiation, metrics, sampling
from ._version import __version__
from .assessment import validate
from .basis import ActiveBasis, MonomialLibrary, Term, n_features, term_support
from .differentiation import (
    Differentiator,
    FiniteDifference,
    KalmanSmoother,
    SavitzkyGolay,
    SmoothingSpline,
    Whittaker,
    get_differentiator,
    list_differentiators,
)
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
from .refine import RefineResult, refine_simulation_error
from .selection import SelectionResult, information_criterion, select_model
from .simulation import SimulationResult
from .solvers import STLSQ, ExactSolver, LeastSquares, Ridge, Solver, get_solver

__all__ = [
    "STLSQ",
    "ActiveBasis",
    "DataError",
    "Differentiator",
    "ExactSolver",
    "FiniteDifference",
    "IOSimulation",
    "IllConditionedWarning",
    "KalmanSmoother",
    "LeastSquares",
    "ModelFileError",
    "MonomialLibrary",
    "NotFittedError",
    "RefineResult",
    "Ridge",
    "SamplingWarning",
    "SavitzkyGolay",
    "SelectionResult",
    "SimulationResult",
    "SimulationWarning",
    "SingularMatrixError",
    "SmoothingSpline",
    "Solver",
    "TaylorIOModel",
    "TaylorModel",
    "Term",
    "ValidationReport",
    "Whittaker",
    "__version__",
    "differentiation",
    "get_differentiator",
    "get_solver",
    "information_criterion",
    "list_differentiators",
    "load_model",
    "metrics",
    "n_features",
    "refine_simulation_error",
    "sampling",
    "save_model",
    "select_model",
    "term_support",
    "validate",
]


def __getattr__(name: str) -> object:
    """``taylorid.derivatives``: the deprecated name of `taylorid.differentiation`."""
    if name == "derivatives":
        import importlib

        return importlib.import_module(".derivatives", __name__)
    raise AttributeError(f"module 'taylorid' has no attribute {name!r}")
