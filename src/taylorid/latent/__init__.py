"""`TaylorIOModel`: Taylor state-space models with latent states, from inputs and outputs.

Subspace identification (`subspace`) gives the linear start; `_init` the first Taylor
terms; `_stages` the simulation-error minimisation and its stress test.
"""

from ..files._persistence import builtin_model_kind
from . import subspace
from ._model import TaylorIOModel

__all__ = ["TaylorIOModel", "subspace"]

builtin_model_kind("io", TaylorIOModel)
