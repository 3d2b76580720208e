"""What is said about a fitted system: equations, error figures, validation and reports.

Everything here takes a fitted `taylorid.dynamics.TaylorSystem` (or the estimator that
holds one), whichever estimator built it.
"""

from . import metrics
from ._compare import Comparison, compare
from ._report import report
from ._validation import (
    ResidualAnalysis,
    ValidationReport,
    free_run_rows,
    residual_analysis,
    validate,
    validate_outputs,
    validate_states,
)

__all__ = [
    "Comparison",
    "ResidualAnalysis",
    "ValidationReport",
    "compare",
    "free_run_rows",
    "metrics",
    "report",
    "residual_analysis",
    "validate",
    "validate_outputs",
    "validate_states",
]
