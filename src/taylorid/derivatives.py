"""Deprecated alias of `taylorid.differentiation` (renamed in 0.2 so that the module, the
``differentiation`` parameter, the `Differentiator` base class and the
``--differentiation`` flag share one word). Importing it warns; it will be removed
in the next version.
"""

from __future__ import annotations

import warnings

from .differentiation import *  # noqa: F403
from .differentiation import __all__  # noqa: F401

warnings.warn(
    "taylorid.derivatives is deprecated; import taylorid.differentiation instead.",
    DeprecationWarning,
    stacklevel=2,
)
