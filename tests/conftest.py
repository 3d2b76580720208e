import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

REPO_SIBLING_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def data_folder() -> Path | None:
    """The benchmark data: ``$TAYLORID_DATA`` if set, else ``../shared/data`` beside the repo."""
    env = os.environ.get("TAYLORID_DATA")
    folder = Path(env) if env else REPO_SIBLING_DATA
    return folder if folder.is_dir() else None


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Compile every kernel once per test process (`compile_kernels`; ``make`` compiles
    them after installing, so this loads them from Numba's cache), before any test times
    a fit, so that the command-line tests' subprocesses load them too instead of each
    compiling under a timeout."""
    from taylorid import compile_kernels

    compile_kernels()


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
            "(folders silverbox/, emps/, bouc_wen/, daisy_robot_arm/, cascaded_tanks/, "
            "wiener_hammerstein_2009/) to run these tests"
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


@pytest.fixture(scope="session")
def duffing_record():
    """``(u, y)``: 1,500 samples of `_duffing_map` under a Gaussian input (seed 8)."""
    u = 0.3 * np.random.default_rng(8).normal(size=1500)
    return u, _duffing_map(u)


def _blind_drive(u, seed, noise=0.02, blind=True, internal=False):
    """Coupled drives: a belt and a spring-held pulley, a lightly damped third-order linear
    plant under a zero-mean input, the pulley's speed read by a pulse counter that cannot
    tell its direction (``blind=False``: by one that can). ``internal``: the speed itself,
    the internal signal."""
    rng = np.random.default_rng(seed)
    x, y = np.zeros(3), np.empty(len(u))
    for k in range(len(u)):
        y[k] = x[1] if internal or not blind else abs(x[1])
        x = np.array([0.8 * x[0] + 0.2 * u[k], 0.9 * x[1] + 0.3 * x[2] + 0.1 * x[0],
                      -0.3 * x[1] + 0.9 * x[2]])  # fmt: skip
    return y if internal else y + noise * y.std() * rng.normal(size=len(u))


@pytest.fixture(scope="session")
def blind_drive():
    """``y = blind_drive(u, seed, noise=0.02, blind=True, internal=False)`` (`_blind_drive`)."""
    return _blind_drive


def _bouc_wen_record(K: int, seed: int, fs: float = 750.0) -> tuple[np.ndarray, np.ndarray]:
    """The Bouc-Wen oscillator of the benchmark (its constants), a random-phase multisine of
    5 to 150 Hz and 50 N RMS in, the displacement out with 1 % noise. The hysteresis is a
    third state: ``z' = alpha v - beta (gamma |v| z + delta v |z|)``."""
    rng = np.random.default_rng(seed)
    t = np.arange(K) / fs
    u = sum(np.cos(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)) for f in np.arange(5, 150, 0.73))
    u = 50.0 * u / u.std()

    def rhs(s: np.ndarray, f: float) -> np.ndarray:
        y, v, z = s
        dz = 5e4 * v - 1e3 * (0.8 * abs(v) * z - 1.1 * v * abs(z))
        return np.array([v, (f - 10.0 * v - 5e4 * y - z) / 2.0, dz])

    s, out, h = np.zeros(3), np.empty(K), 1 / fs / 10
    for i in range(K):
        out[i] = s[0]
        for _ in range(10):
            k1 = rhs(s, u[i])
            k2 = rhs(s + h / 2 * k1, u[i])
            k3 = rhs(s + h / 2 * k2, u[i])
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + rhs(s + h * k3, u[i]))
    return u, out + 0.01 * out.std() * rng.normal(size=K)


@pytest.fixture(scope="session")
def bouc_wen():
    """``bouc_wen(K, seed)``: a record of the Bouc-Wen oscillator (`_bouc_wen_record`)."""
    return _bouc_wen_record


def _friction_mass_record(K: int, seed: int, dt: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """A mass on a spring with Coulomb, viscous and Stribeck friction: force in, position out.

    ``F(v) = (Fc + (Fs - Fc) exp(-(v / vs)^2)) sign(v) + c v`` (the sign as a tanh of width
    0.002, far below the velocities that matter), with Fs > Fc: the mass sticks and slips.
    The force is a random staircase held 20 to 80 samples; 0.2 % noise on the position.
    """
    rng = np.random.default_rng(seed)
    levels = rng.uniform(-1.5, 1.5, K // 20 + 1)
    u = np.repeat(levels, rng.integers(20, 80, len(levels)))[:K]
    fc, fs, vs, c, k = 0.4, 0.6, 0.1, 0.3, 2.0
    x = v = 0.0
    y, h = np.empty(K), dt / 10
    for i in range(K):
        y[i] = x
        for _ in range(10):
            friction = (fc + (fs - fc) * np.exp(-((v / vs) ** 2))) * np.tanh(v / 0.002) + c * v
            v += h * (u[i] - k * x - friction)
            x += h * v
    return u, y + 0.002 * rng.normal(size=K)


@pytest.fixture(scope="session")
def friction_mass():
    """``friction_mass(K, seed, dt=0.01)``: a record of the mass with Coulomb, viscous and
    Stribeck friction (`_friction_mass_record`)."""
    return _friction_mass_record


def _refused_after(model, path, section, change, field):
    """Save ``model`` to ``path``, ``change`` its file's ``model.<section>`` dict, and check
    that reading it back is refused with a `ModelFileError` naming ``field``."""
    from taylorid import ModelFileError, load_model, save_model

    save_model(model, path)
    doc = json.loads(path.read_text(), parse_constant=float)
    change(doc["model"]["system"]["structure"][section])  # the structure's own fields
    path.write_text(json.dumps(doc))
    field = field.replace("model.", "model.system.structure.", 1)
    with pytest.raises(ModelFileError, match=re.escape(f"field '{field}'")):
        load_model(path)


@pytest.fixture(scope="session")
def refused_after():
    """``refused_after(model, path, section, change, field)``: a tampered file is refused."""
    return _refused_after


def _kernels_agree(form, theta, x0, u):
    """Check that the compiled kernel gives the NumPy path's outputs (1e-12) and their
    Jacobian in the parameters and the initial states (1e-10 of its largest entry)."""
    from taylorid.dynamics import simulate_windows
    from taylorid.simulation._kernels import kernel_applies, use_kernel

    pytest.importorskip("numba", reason="the compiled kernel needs numba (taylorid[fast])")
    assert kernel_applies(form)
    out = {}
    for k in ("numpy", "numba"):
        with use_kernel(k):
            out[k] = simulate_windows(form, theta, x0, u, sensitivities=True, wrt_x0=True)
    np.testing.assert_allclose(out["numba"][0], out["numpy"][0], rtol=0, atol=1e-12)
    assert np.abs(out["numba"][1] - out["numpy"][1]).max() < 1e-10 * np.abs(out["numpy"][1]).max()


@pytest.fixture(scope="session")
def kernels_agree():
    """``kernels_agree(form, theta, x0, u)``: the compiled kernel equals the NumPy path."""
    return _kernels_agree
