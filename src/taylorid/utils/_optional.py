"""Optional dependencies, imported at use time with an install hint."""

from __future__ import annotations

import importlib
from types import ModuleType

_EXTRAS = {
    "matplotlib": "plot",
    "pandas": "pandas",
    "pyarrow": "parquet",
    "h5py": "hdf5",
    "dask": "dask",
    "control": "control",
    "numba": "fast",
}


def is_dask(a: object) -> bool:
    """Whether ``a`` is a Dask collection (an array, a dataframe), without importing Dask."""
    return type(a).__module__.split(".")[0] == "dask"


def require(module: str) -> ModuleType:
    """Import ``module`` or raise ImportError naming the extra that installs it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        top = module.split(".")[0]
        extra = _EXTRAS.get(top, top)
        raise ImportError(
            f"This feature needs {top}, which is not installed. "
            f"Install it with: pip install 'taylorid[{extra}]'"
        ) from None


def pyplot() -> ModuleType:
    """matplotlib.pyplot with the non-interactive Agg backend."""
    mpl = require("matplotlib")
    mpl.use("Agg")
    return require("matplotlib.pyplot")
