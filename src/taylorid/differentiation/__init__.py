"""Derivative estimators for measured states: ``x'`` from ``x`` and ``t``.

Each estimator is registered by name (`register`), so the command line and the
model files choose one by string and one contract test runs over all of them.
"""

from ._estimators import (
    AutoDifferentiator,
    Differentiator,
    FiniteDifference,
    KalmanSmoother,
    SavitzkyGolay,
    SmoothingSpline,
    Whittaker,
    get_differentiator,
    list_differentiators,
    register,
)

__all__ = [
    "AutoDifferentiator",
    "Differentiator",
    "FiniteDifference",
    "KalmanSmoother",
    "SavitzkyGolay",
    "SmoothingSpline",
    "Whittaker",
    "get_differentiator",
    "list_differentiators",
    "register",
]
