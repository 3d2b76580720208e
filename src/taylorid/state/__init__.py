"""`TaylorModel`: the estimator for measured states, and what it is built from.

Experiments (`collect`), formulations (derivative, integral, discrete), block sources
of basis rows, model selection and simulation-error refinement.
"""

from ..files._persistence import builtin_model_kind
from ._model import TaylorModel
from ._refine import RefineResult, refine_simulation_error
from ._selection import SelectionResult, information_criterion, select_model

__all__ = [
    "RefineResult",
    "SelectionResult",
    "TaylorModel",
    "information_criterion",
    "refine_simulation_error",
    "select_model",
]

builtin_model_kind("state", TaylorModel)
