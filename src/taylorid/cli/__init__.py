"""The ``taylorid`` command line.

User errors (bad data, bad options, unreadable files) print one line on
standard error and exit with status 2; no traceback. The commands are
grouped by job: `taylorid.cli.fit`, `taylorid.cli.run` (a model on data),
`taylorid.cli.studies` (the built-in studies), `taylorid.cli.kernels` (compiling
the kernels ahead of the first fit).
"""

from __future__ import annotations

from . import control, fit, kernels, run, studies  # noqa: F401  (each registers its commands on the app)
from ._app import USER_ERRORS, app, main, printable

__all__ = ["USER_ERRORS", "app", "main", "printable"]
