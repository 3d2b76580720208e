"""Exceptions and warnings raised by taylorid.

Every error is a subclass of a built-in exception, so ``except ValueError``
keeps working, while callers who want to be specific can catch ours.
"""

from __future__ import annotations

__all__ = [
    "BudgetWarning",
    "DataError",
    "FloorWarning",
    "IllConditionedWarning",
    "ModelFileError",
    "NotFittedError",
    "OutlierWarning",
    "SamplingWarning",
    "SimulationWarning",
    "SingularMatrixError",
]


class DataError(ValueError):
    """Input data that cannot be used as given (shape, NaN, time axis, ...)."""


class SingularMatrixError(DataError):
    """The regression matrix is singular or numerically singular."""


class ModelFileError(ValueError):
    """A model file that is malformed, truncated, or of an unsupported version."""


class NotFittedError(ValueError, AttributeError):
    """An estimator was used before ``fit``."""


class IllConditionedWarning(UserWarning):
    """The regression matrix is ill-conditioned; coefficients may be inaccurate."""


class SimulationWarning(RuntimeWarning):
    """A simulation stopped early (divergence, step limit, solver failure)."""


class SamplingWarning(UserWarning):
    """The time axis is not uniform, or its stamps look rounded to a coarse clock."""


class OutlierWarning(UserWarning):
    """A few samples dominate a signal's spread: scaled by the others, and named."""


class BudgetWarning(UserWarning):
    """A fit is estimated to take long: what it costs and what makes it cheaper."""


class FloorWarning(UserWarning):
    """A fitted model does not beat the mean or a least-squares ARX on held-out data."""
