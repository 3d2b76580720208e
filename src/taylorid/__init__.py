"""taylorid: nonlinear state-space identification with multivariable Taylor polynomials.

The model is ``x' = f(x, u)``, ``y = g(x, u)`` where every ``f_i`` and ``g_j``
is a polynomial in the states and inputs (plus optional named extra terms),
fitted by linear algebra from samples of states, inputs and derivatives
(`TaylorModel`), or with latent states from inputs and outputs alone
(`TaylorIOModel`). Both produce a `TaylorSystem` (``system_``).

The subpackages, lowest layer first: ``utils`` (private), ``basis``,
``differentiation``, ``design``, ``files``, ``solvers``, ``dynamics``,
``reporting``, ``state`` and ``latent`` (the estimators), ``studies``, ``cli``.
"""

from __future__ import annotations

import os

# How OpenBLAS's threads wait between products, set before NumPy loads OpenBLAS (its
# only chance: OpenBLAS reads it once, when it loads; a value already set stands). A
# simulation-error fit alternates a parallel kernel pass over its windows with the Gram
# product J'J of its Jacobian; after each product OpenBLAS's threads spin (2**28 cycles
# by default) on the cores the next pass needs: a pass of Silverbox's short windows took
# 43 ms right after a product, 22 ms alone. At 2**4 they sleep at once: Silverbox's fit
# took 23 s instead of 37, with the same figures to every digit (waiting changes no
# arithmetic). Where NumPy is imported before taylorid, set OPENBLAS_THREAD_TIMEOUT=4 in
# the environment instead; the `taylorid` command imports this package first.
os.environ.setdefault("OPENBLAS_THREAD_TIMEOUT", "4")

from . import differentiation
from ._version import __version__
from .basis import (
    ActiveBasis,
    MonomialLibrary,
    Term,
    list_term_kinds,
    n_features,
    register_term_kind,
    term_support,
)
from .design import sampling, signals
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
from .dynamics import (
    IOSimulation,
    Linearization,
    Record,
    Scaling,
    Simulation,
    SimulationResult,
    TaylorSystem,
    WindowEstimator,
    compile_kernels,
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
from .files import list_readers, load_model, read_table, register_reader, save_model
from .latent import TaylorIOModel
from .reporting import Comparison, ValidationReport, compare, metrics, report, validate
from .solvers import (
    STLSQ,
    ExactSolver,
    LeastSquares,
    Ridge,
    Solver,
    get_solver,
    list_solvers,
    register_solver,
)
from .state import (
    RefineResult,
    SelectionResult,
    TaylorModel,
    information_criterion,
    refine_simulation_error,
    select_model,
)
from .structures import (
    BranchedLaggedStructure,
    BranchedStructure,
    HystereticStructure,
    LaggedStructure,
    StateSpaceStructure,
    Structure,
    register_structure,
    structure_kinds,
    unregister_structure,
)
from .utils import _compat

__all__ = [
    "STLSQ",
    "ActiveBasis",
    "BranchedLaggedStructure",
    "BranchedStructure",
    "Comparison",
    "DataError",
    "Differentiator",
    "ExactSolver",
    "FiniteDifference",
    "HystereticStructure",
    "IOSimulation",
    "IllConditionedWarning",
    "KalmanSmoother",
    "LaggedStructure",
    "LeastSquares",
    "Linearization",
    "ModelFileError",
    "MonomialLibrary",
    "NotFittedError",
    "Record",
    "RefineResult",
    "Ridge",
    "SamplingWarning",
    "SavitzkyGolay",
    "Scaling",
    "SelectionResult",
    "Simulation",
    "SimulationResult",
    "SimulationWarning",
    "SingularMatrixError",
    "SmoothingSpline",
    "Solver",
    "StateSpaceStructure",
    "Structure",
    "TaylorIOModel",
    "TaylorModel",
    "TaylorSystem",
    "Term",
    "ValidationReport",
    "Whittaker",
    "WindowEstimator",
    "__version__",
    "compare",
    "compile_kernels",
    "differentiation",
    "get_differentiator",
    "get_solver",
    "information_criterion",
    "list_differentiators",
    "list_readers",
    "list_solvers",
    "list_term_kinds",
    "load_model",
    "metrics",
    "n_features",
    "read_table",
    "refine_simulation_error",
    "register_reader",
    "register_solver",
    "register_structure",
    "register_term_kind",
    "report",
    "sampling",
    "save_model",
    "select_model",
    "signals",
    "structure_kinds",
    "term_support",
    "unregister_structure",
    "validate",
]

_compat.install()
