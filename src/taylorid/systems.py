"""Deprecated alias of `taylorid.studies.systems` (moved in 0.2, with the paper study and the
demo, apart from the estimators). Importing it warns; it will be removed in the next version.
"""

from __future__ import annotations

import warnings

from .studies.systems import *  # noqa: F403
from .studies.systems import __all__  # noqa: F401

warnings.warn(
    "taylorid.systems is deprecated; import taylorid.studies.systems instead.",
    DeprecationWarning,
    stacklevel=2,
)
