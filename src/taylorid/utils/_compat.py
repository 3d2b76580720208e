"""The module paths of taylorid 0.1, kept one version: ``taylorid.model`` and the like.

The flat modules moved into subpackages. Importing an old path gives the module
at its new place (the same objects) with a `DeprecationWarning` naming it. No
module under an old name is ever executed twice.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings
from types import ModuleType
from typing import Any

__all__ = ["MOVED", "install"]

#: Old module path (under ``taylorid.``) -> new one.
MOVED = {
    "signals": "design.signals",
    "streaming": "solvers.streaming",
    "fitting": "solvers._fitting",
    "frols": "solvers._frols",
    "forms": "structures",
    "simerror": "simulation._windows",
    "records": "simulation._record",
    "model": "state._model",
    "trajectories": "state._trajectories",
    "formulations": "state._formulations",
    "sources": "state._sources",
    "statefile": "state._file",
    "selection": "state._selection",
    "refine": "state._refine",
    "iomodel": "latent._model",
    "ioinit": "latent._init",
    "iostages": "latent._stages",
    "iofile": "latent._file",
    "subspace": "latent.subspace",
    "io": "files._readers",
    "modelfile": "files._modelfile",
    "persistence": "files._persistence",
    "printing": "reporting._printing",
    "assessment": "reporting._validation",
    "metrics": "reporting.metrics",
    "statetasks": "cli._state_jobs",
    "iotasks": "cli._io_jobs",
    "sampling": "design.sampling",
}
# ``taylorid.basis``, ``.differentiation``, ``.solvers``, ``.files`` and ``.simulation`` are
# packages now, and hold every public name their modules had.


class _Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Resolves ``taylorid.<old>`` to a module that forwards to the new one."""

    def find_spec(self, fullname: str, path: Any, target: Any = None) -> Any:
        head, _, tail = fullname.partition(".")
        if head != "taylorid" or tail not in MOVED or MOVED[tail] == tail:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec: Any) -> ModuleType | None:
        return None

    def exec_module(self, module: ModuleType) -> None:
        new = "taylorid." + MOVED[module.__name__.partition(".")[2]]
        warnings.warn(
            f"{module.__name__} moved to {new}; the old path goes in the next version.",
            DeprecationWarning,
            stacklevel=2,
        )
        target = importlib.import_module(new)
        module.__dict__.update(
            {k: v for k, v in vars(target).items() if not (k.startswith("__") and k.endswith("__"))}
        )
        module.__dict__["__getattr__"] = lambda name: getattr(target, name)
        module.__dict__["__all__"] = getattr(target, "__all__", [])


def install() -> None:
    """Put the finder on ``sys.meta_path`` once."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.append(_Finder())
