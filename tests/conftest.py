import os
from pathlib import Path

import numpy as np
import pytest

REPO_SIBLING_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def data_folder() -> Path | None:
    """The benchmark data: ``$TAYLORID_DATA`` if set, else ``../shared/data`` beside the repo."""
    env = os.environ.get("TAYLORID_DATA")
    folder = Path(env) if env else REPO_SIBLING_DATA
    return folder if folder.is_dir() else None


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The benchmark data folder; skipped with a reason where absent, a failure in CI.

    ``.ci/run`` sets ``TAYLORID_REQUIRE_DATA=1``, which turns the skip into a
    failure, so CI always runs the real-data tests.
    """
    folder = data_folder()
    if folder is None:
        where = os.environ.get("TAYLORID_DATA") or str(REPO_SIBLING_DATA)
        msg = (
            f"benchmark data not found at {where}: set TAYLORID_DATA=/path/to/data "
            "(folders silverbox/, emps/, bouc_wen/, daisy_robot_arm/) to run these tests"
        )
        if os.environ.get("TAYLORID_REQUIRE_DATA"):
            pytest.fail(msg + " (TAYLORID_REQUIRE_DATA is set)")
        pytest.skip(msg)
    return folder


@pytest.fixture(scope="session")
def benchmark_run(shared_data):
    """``benchmark_run(name)``: that benchmark's `run_benchmark` on the shared data (once per
    test process), with the scores of the model chosen on estimation data and of its
    linear one. Each benchmark's figures are in a file of their own, so that the test
    workers share the fits."""
    from taylorid.studies.benchmarks import run_benchmark

    runs = {}

    def run(name: str):
        if name not in runs:
            res = run_benchmark(name, shared_data / name)
            chosen = next(iter(res.scores.values()))
            runs[name] = res, chosen, res.scores["taylorid linear (same run)"]
        return runs[name]

    return run


@pytest.fixture(scope="session")
def duffing():
    """The forced Duffing oscillator and one simulated 40 s experiment."""
    from taylorid.studies.systems import Duffing

    t = np.linspace(0, 40, 8001)
    u = 0.8 * np.sin(0.7 * t) + 0.5 * np.sin(2.3 * t)
    return Duffing(), Duffing().simulate(t, u, x0=[0.5, 0.0])


def _duffing_map(u, x0=(0.0, 0.0)):
    """A discrete Duffing-like map with a cubic in its output state; y = x1."""
    x = np.array(x0, float)
    y = np.empty(len(u))
    for k in range(len(u)):
        y[k] = x[0]
        x = np.array([0.8 * x[0] + 0.3 * x[1], -0.3 * x[0] + 0.8 * x[1] + u[k] - 0.2 * x[0] ** 3])
    return y


@pytest.fixture(scope="session")
def duffing_map():
    """``y = duffing_map(u, x0=(0, 0))``: the input-output tests' discrete system."""
    return _duffing_map
