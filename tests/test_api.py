"""The public API: what `taylorid` exports, and the deprecated names kept for one version."""

import importlib

import pytest

import taylorid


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


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("taylorid.derivatives", "taylorid.differentiation"),
        ("taylorid.systems", "taylorid.studies.systems"),
    ],
)
def test_renamed_modules_keep_a_warning_alias(old, new):
    module = importlib.import_module(old)
    with pytest.warns(DeprecationWarning, match=f"{old} is deprecated; import {new}"):
        module = importlib.reload(module)
    target = importlib.import_module(new)
    for name in target.__all__:
        assert getattr(module, name) is getattr(target, name)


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
