"""The public API: what `taylorid` exports, and the deprecated names kept for one version."""

import importlib
import sys

import pytest

import taylorid
from taylorid.utils._compat import MOVED


def test_every_public_estimator_is_exported():
    for name in (
        "TaylorModel",
        "TaylorIOModel",
        "Whittaker",
        "KalmanSmoother",
        "Differentiator",
        "select_model",
        "refine_simulation_error",
        "validate",
        "ActiveBasis",
    ):
        assert name in taylorid.__all__ and hasattr(taylorid, name), name
    for name in taylorid.__all__:
        assert hasattr(taylorid, name), name


@pytest.mark.parametrize(("old", "new"), sorted(MOVED.items()))
def test_every_moved_module_path_keeps_a_warning_alias(old, new):
    sys.modules.pop(f"taylorid.{old}", None)
    with pytest.warns(DeprecationWarning, match=f"taylorid.{old} moved to taylorid.{new}"):
        module = importlib.import_module(f"taylorid.{old}")
    target = importlib.import_module(f"taylorid.{new}")
    names = getattr(target, "__all__", [])
    assert names, new
    for name in names:
        assert getattr(module, name) is getattr(target, name)


@pytest.mark.parametrize("gone", ["taylorid.derivatives", "taylorid.systems", "taylorid.report"])
def test_the_aliases_deprecated_last_version_are_gone(gone):
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module(gone)


def test_the_documented_subpackages_export_their_names():
    for pkg in ("basis", "differentiation", "design", "solvers", "simulation", "structures",
                "dynamics", "state", "latent"):  # fmt: skip
        mod = importlib.import_module(f"taylorid.{pkg}")
        for name in mod.__all__:
            assert hasattr(mod, name), (pkg, name)
    for pkg in ("files", "reporting"):
        mod = importlib.import_module(f"taylorid.{pkg}")
        assert all(hasattr(mod, n) for n in mod.__all__), pkg


def test_the_old_cli_flag_still_works(tmp_path):
    import numpy as np

    from taylorid.cli import main

    t = np.linspace(0, 10, 501)
    data = tmp_path / "log.csv"
    data.write_text("t,a,b\n" + "\n".join(f"{v:.17g},{np.sin(v):.17g},{np.cos(v):.17g}" for v in t))
    for flag in ("--differentiation", "--derivative"):
        argv = ["taylorid", "fit", str(data), "-x", "a,b", "-t", "t", flag, "fd"]
        argv += ["--degrees", "1", "-o", str(tmp_path / f"m{flag}.json"), "--json"]
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr("sys.argv", argv)
            main()
        model = taylorid.load_model(tmp_path / f"m{flag}.json")
        assert model.differentiation_.registry_name == "fd"


@pytest.mark.parametrize(("given", "expected"), [(None, "4"), ("9", "9")])
def test_importing_the_package_sets_how_openblas_waits_and_a_users_value_stands(given, expected):
    import os
    import subprocess

    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_THREAD_TIMEOUT"}
    if given is not None:
        env["OPENBLAS_THREAD_TIMEOUT"] = given
    code = "import os, taylorid; print(os.environ['OPENBLAS_THREAD_TIMEOUT'])"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == expected


def test_taylorid_report_is_the_function_not_the_old_module_path():
    """``taylorid.report`` was an alias of ``taylorid.reporting._html``; it is the public
    report function now, and importing the old path does not replace it."""
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("taylorid.report")
    assert callable(taylorid.report) and taylorid.report.__module__ == "taylorid.reporting._report"
