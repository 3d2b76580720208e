"""The compiled step kernel against the NumPy path: same outputs, states and Jacobians."""

import numpy as np
import pytest

from taylorid import TaylorIOModel
from taylorid.dynamics import simulate_windows
from taylorid.simulation._kernels import active_kernel, kernel_applies, use_kernel

pytest.importorskip("numba", reason="the compiled kernel needs numba (pip install taylorid[fast])")

CASES = [
    {"sensitivities": True},
    {"wrt_x0": True},
    {"sensitivities": True, "wrt_x0": True},
    {"states": True},
    {"sensitivities": True, "bound": 0.3},  # clipped states: zero sensitivities there
    {"sensitivities": True, "jac_from": 50},  # a burn-in's rows not kept
]


@pytest.fixture(scope="module", params=["discrete", "continuous"])
def fitted(request, duffing_map):
    rng = np.random.default_rng(3)
    u = 0.3 * rng.normal(size=2000)
    y = duffing_map(u)
    cont = request.param == "continuous"
    model = TaylorIOModel(
        n_states=2 if cont else 3, degrees=(1, 2, 3), max_iter=2, time=request.param, substeps=2
    )
    return model.fit(u, y, dt=1.0)


@pytest.mark.parametrize("kwargs", CASES, ids=lambda k: "+".join(k))
def test_kernel_equals_the_numpy_path(fitted, kwargs):
    rng = np.random.default_rng(4)
    form, theta = fitted.form_, fitted.theta_
    assert kernel_applies(form)
    x0 = 0.5 * rng.normal(size=(6, form.n))
    u = 0.5 * rng.normal(size=(6, 200, 1))
    with use_kernel("numpy"):
        ref = simulate_windows(form, theta, x0, u, **kwargs)
    with use_kernel("numba"):
        assert active_kernel() == "numba"
        got = simulate_windows(form, theta, x0, u, **kwargs)
    for a, b in zip(ref, got, strict=True):
        if a is None:
            assert b is None
            continue
        assert a.shape == b.shape
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-10 * np.abs(a).max())


def test_kernel_choice_is_checked(monkeypatch):
    with pytest.raises(ValueError, match="kernel must be one of"):
        with use_kernel("fortran"):
            pass
    monkeypatch.setenv("TAYLORID_KERNEL", "gpu")
    with pytest.raises(ValueError, match="TAYLORID_KERNEL must be one of"):
        active_kernel()
    monkeypatch.setenv("TAYLORID_KERNEL", "numpy")
    assert active_kernel() == "numpy"


def test_linear_recursion_equals_the_numpy_loop():
    from taylorid.simulation._kernels import lti_recursion

    rng = np.random.default_rng(5)
    M = 0.3 * rng.normal(size=(4, 4))
    for drive, x0 in ((rng.normal(size=(300, 4)), rng.normal(size=4)),
                      (rng.normal(size=(300, 4, 3)), rng.normal(size=(4, 3)))):  # fmt: skip
        with use_kernel("numpy"):
            ref = lti_recursion(M, drive, x0)
        with use_kernel("numba"):
            got = lti_recursion(M, drive, x0)
        x = np.array(x0, float)
        for k in range(len(drive) - 1):  # the definition, written out
            x = M @ x + drive[k]
        np.testing.assert_allclose(ref[-1], x, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("continuous", [False, True])
def test_hysteresis_loop_compiled_is_the_scalar_loop_to_the_bit(continuous):
    """The fit's hysteresis start runs a grid of loops along the whole record: compiled,
    they must be the Python loop's steps exactly (shapes with |gamma| < beta, a gamma of
    either sign, the small-``a`` series, and Euler's step diverging to inf)."""
    from taylorid.structures import loop

    drive = 0.3 * np.random.default_rng(2).normal(size=5000)
    drive[100:120] = 1e-6  # a << 1e-4: the series branch
    cases = [(0.5, 0.2, 0.01), (2.0, -1.0, 0.01), (0.0, 0.0, 0.01), (1.0, 0.5, 1e4)]
    for beta, gamma, dt in cases:
        with use_kernel("numpy"):
            ref = loop(drive * (1e3 if dt > 1 else 1.0), beta, gamma, continuous, dt)
        with use_kernel("numba"):
            got = loop(drive * (1e3 if dt > 1 else 1.0), beta, gamma, continuous, dt)
        np.testing.assert_array_equal(got, ref)
        if continuous and dt > 1:
            assert np.isinf(ref[-1])  # the diverging case did diverge


def test_numbas_threads_wait_passively_unless_the_user_said_otherwise():
    import subprocess
    import sys

    code = (
        "import os; from taylorid.simulation._kernels import _compiled; _compiled(); "
        "print(os.environ['OMP_WAIT_POLICY'])"
    )

    def run(env: dict[str, str]) -> str:
        import os

        base = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
        out = subprocess.run(
            [sys.executable, "-c", code], env={**base, **env}, capture_output=True, text=True
        )
        assert out.returncode == 0, out.stderr
        return out.stdout.strip()

    assert run({}) == "PASSIVE"
    assert run({"OMP_WAIT_POLICY": "ACTIVE"}) == "ACTIVE"


@pytest.mark.parametrize("structure", ["state", "lagged"])
def test_the_jacobian_after_a_burn_in_is_the_full_ones_rows_to_the_bit(structure, duffing_map):
    rng = np.random.default_rng(5)
    u = 0.3 * rng.normal(size=1500)
    kw = {"structure": "lagged", "lags": (2, 2)} if structure == "lagged" else {"n_states": 2}
    model = TaylorIOModel(degrees=(1, 3), max_iter=1, **kw).fit(u, duffing_map(u))
    form, theta = model.form_, model.theta_
    x0 = 0.1 * rng.normal(size=(4, form.n))
    uw = 0.3 * rng.normal(size=(4, 120, 1))
    for kernel in ("numpy", "numba"):
        with use_kernel(kernel):
            y, full, _ = simulate_windows(form, theta, x0, uw, sensitivities=True)
            y2, part, _ = simulate_windows(form, theta, x0, uw, sensitivities=True, jac_from=40)
        assert part.shape == (4, 80, 1, form.n_params)
        np.testing.assert_array_equal(y2, y)
        np.testing.assert_array_equal(part, full[:, 40:])
    with pytest.raises(ValueError, match="jac_from must be between 0 and the window length 120"):
        simulate_windows(form, theta, x0, uw, sensitivities=True, jac_from=121)
