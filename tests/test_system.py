"""`TaylorSystem`: one fitted system for both estimators, and what takes it.

Simulation, validation, export, save and linearisation give the same results
through ``system_`` as through the estimator, for both kinds; the linearisation
agrees with python-control's and with the known linear part.
"""

import numpy as np
import pytest

import taylorid as ti
from taylorid.dynamics import TaylorSystem
from taylorid.exceptions import DataError, ModelFileError


@pytest.fixture(scope="module")
def measured(duffing):
    _, data = duffing
    t = data.t
    model = ti.TaylorModel(degrees=(1, 3)).fit(data.x, data.u, x_dot=data.x_dot, t=t)
    return model, data


@pytest.fixture(scope="module")
def latent(duffing_map):
    rng = np.random.default_rng(0)
    u = 0.3 * rng.normal(size=3000)
    y = duffing_map(u)
    model = ti.TaylorIOModel(n_states=2, degrees=(1, 3), max_iter=20).fit(u[:2400], y[:2400])
    return model, u, y


def test_both_estimators_produce_one_system_type(measured, latent):
    assert type(measured[0].system_) is type(latent[0].system_) is TaylorSystem
    assert measured[0].system_.kind == "measured" and latent[0].system_.kind == "latent"
    assert "2 states" in repr(latent[0].system_)


def test_measured_simulation_and_callables_go_through_the_system(measured):
    model, data = measured
    direct = model.simulate(data.u[:2000], t=data.t[:2000], x0=data.x[0])
    with pytest.warns(DeprecationWarning, match=r"simulate\(x0, t, u\) is deprecated"):
        former = model.simulate(data.x[0], data.t[:2000], data.u[:2000])
    np.testing.assert_array_equal(former.x, direct.x)
    through = model.system_.simulate(data.u[:2000], x0=data.x[0], t=data.t[:2000])
    np.testing.assert_array_equal(direct.x, through.x)
    z = np.column_stack([data.x[:50], data.u[:50]])
    rows = model.basis_.transform(z) @ model.coef_.T
    np.testing.assert_allclose(model.system_.f(0.0, data.x[:50], data.u[:50]), rows, atol=1e-12)
    np.testing.assert_allclose(model.f(0.0, data.x[7], data.u[7]), rows[7], atol=1e-12)
    assert ti.metrics.nrmse(data.x[:2000], direct.x).max() < 1e-3


def test_measured_linearisation_is_the_known_linear_part(measured):
    model, _ = measured
    # x1' = x2, x2' = -x1 - 0.2 x2 - 0.5 x1^3 + u: at the origin A = [[0, 1], [-1, -0.2]]
    A, B, C, _ = model.system_.linearize()
    np.testing.assert_allclose(A, [[0, 1], [-1, -0.2]], atol=1e-3)
    np.testing.assert_allclose(B, [[0], [1]], atol=1e-3)
    np.testing.assert_allclose(C, np.eye(2))  # no output equation: y = x
    lin = model.system_.linearize(x0=[1.0, 0.0])  # -0.5 x1^3 adds -1.5 x1^2 to A[1, 0]
    assert abs(lin.A[1, 0] - (-1 - 1.5)) < 5e-3
    assert lin.dt is None and np.all(lin.poles().real < 0)


def test_latent_simulation_goes_through_the_system(latent):
    model, u, y = latent
    x0 = model.initial_state(u[2400:], y[2400:], 10)
    direct = model.simulate(u[2400:], x0=x0)
    through = model.system_.simulate(u[2400:], x0=x0)
    np.testing.assert_array_equal(direct.y, through.y)
    assert through.success and ti.metrics.nrmse(y[2410:, None], direct.y[10:])[0] < 0.02
    # f and g in user units: one step of the system from x0
    x1 = model.system_.f(0.0, x0, u[2400])
    np.testing.assert_allclose(x1, through.x[1], atol=1e-12)
    np.testing.assert_allclose(model.system_.g(0.0, x0, u[2400]), through.y[0], atol=1e-12)


def test_latent_linearisation_matches_python_control_and_the_degree_one_model(latent):
    import control  # the [control] extra, in [dev]

    model, _, _ = latent
    system = model.system_
    lin = system.linearize()
    nl = system.to_control()
    ours = nl.linearize(lin.x0, lin.u0)
    np.testing.assert_allclose(ours.A, lin.A, atol=1e-5)
    np.testing.assert_allclose(ours.B, lin.B, atol=1e-5)
    np.testing.assert_allclose(ours.C, lin.C, atol=1e-5)
    np.testing.assert_allclose(ours.D, lin.D, atol=1e-5)
    assert ours.dt == system.dt == 1.0 and isinstance(nl, control.NonlinearIOSystem)
    # the true map's linear part has poles 0.8 +- 0.3j (similarity-invariant)
    poles = np.sort_complex(lin.poles())
    np.testing.assert_allclose(poles, [0.8 - 0.3j, 0.8 + 0.3j], atol=2e-2)


def test_rest_state_is_an_equilibrium(latent):
    model, _, _ = latent
    x = model.rest_state([0.4])
    np.testing.assert_allclose(model.system_.f(0.0, x, [0.4]), x, atol=1e-10)


def test_validation_is_one_function_for_both_kinds(measured, latent):
    model, data = measured
    rep = ti.validate(model, data.x[:2000], data.u[:2000], data.t[:2000])
    assert rep.rows == model.validate(data.x[:2000], data.u[:2000], data.t[:2000]).rows
    io, u, y = latent
    rep = ti.validate(io, u[2400:], y[2400:], init_window=10)
    assert rep.rows[0]["output"] == "y" and rep.rows[0]["free_run_nrmse"] < 0.02
    assert "after an init window of 10 samples" in str(rep)
    with pytest.raises(DataError, match="init_window must be an integer of at least 2"):
        ti.validate(io, u[2400:], y[2400:], init_window=1)


@pytest.mark.parametrize("which", ["measured", "latent"])
def test_python_export_reproduces_f_and_g(which, measured, latent, tmp_path):
    model = (measured if which == "measured" else latent)[0]
    system = model.system_
    namespace: dict = {}
    exec(compile(system.equations("python"), "exported.py", "exec"), namespace)  # our own code
    rng = np.random.default_rng(1)
    for _ in range(5):
        x, u = rng.normal(size=system.n_states), rng.normal(size=system.n_inputs)
        np.testing.assert_allclose(namespace["f"](0, x, u), system.f(0, x, u), atol=1e-9)
        if system.output_equation:
            np.testing.assert_allclose(namespace["g"](0, x, u), system.g(0, x, u), atol=1e-9)
    tex = system.equations("latex")
    assert tex.startswith("\\begin{aligned}") and "&=" in tex


@pytest.mark.parametrize("which", ["measured", "latent"])
def test_save_and_load_keep_the_system(which, measured, latent, tmp_path):
    model = (measured if which == "measured" else latent)[0]
    path = tmp_path / "m.json"
    ti.save_model(model, path)
    back = ti.load_model(path).system_
    system = model.system_
    np.testing.assert_array_equal(back.theta, system.theta)
    u = np.linspace(-0.5, 0.5, 300)[:, None]
    if which == "latent":
        np.testing.assert_array_equal(back.simulate(u).y, system.simulate(u).y)
    else:
        t = np.linspace(0, 3, 300)
        x0 = [0.2, 0.0]
        np.testing.assert_array_equal(
            back.simulate(u, x0=x0, t=t).x, system.simulate(u, x0=x0, t=t).x
        )
    assert back.equations("text") == system.equations("text")


@pytest.mark.parametrize("which", ["measured", "latent"])
def test_the_system_dict_round_trips_and_refuses_a_bad_field(which, measured, latent):
    system = (measured if which == "measured" else latent)[0].system_
    d = system.to_dict()
    back = TaylorSystem.from_dict(d)
    np.testing.assert_array_equal(back.theta, system.theta)
    assert back.equations("text") == system.equations("text")
    d["structure"]["coef"] = d["structure"]["coef"][:-1]
    with pytest.raises(ModelFileError, match="field 'system.structure.coef' has shape"):
        TaylorSystem.from_dict(d)


def test_lagged_systems_linearise_and_print(duffing_map):
    rng = np.random.default_rng(2)
    u = 0.3 * rng.normal(size=2000)
    y = duffing_map(u)
    model = ti.TaylorIOModel(structure="lagged", lags=(2, 2), max_iter=5).fit(u, y)
    system = model.system_
    lin = system.linearize()
    assert lin.A.shape == (system.n_states, system.n_states)
    assert "y~[k] =" in system.equations("text")
    assert "def f(t, x, u):" in system.equations("python")  # the window shift and y[k]
    back = TaylorSystem.from_dict(system.to_dict())
    np.testing.assert_array_equal(back.simulate(u[:100, None]).y, system.simulate(u[:100, None]).y)


def test_one_record_class_reads_arrays_frames_and_benchmark_objects(duffing_map):
    import pandas as pd

    from taylorid import Record

    rng = np.random.default_rng(4)
    u = 0.3 * rng.normal(size=1500)
    y = duffing_map(u)
    frame = pd.DataFrame({"force": u, "pos": y})
    rec = Record.from_data(frame, inputs=["force"], outputs=["pos"], dt=0.5)
    assert rec.u.shape == (1500, 1) and rec.dt == 0.5
    with pytest.raises(DataError, match="no output column 'speed'"):
        Record.from_data(frame, inputs=["force"], outputs=["speed"])

    class BenchmarkData:  # the shape of nonlinear_benchmarks.Input_output_data
        def __init__(self, u, y):
            self.u, self.y = u, y
            self.sampling_time = 0.5
            self.state_initialization_window_length = 7

    model = ti.TaylorIOModel(n_states=2, degrees=(1, 3), max_iter=5)
    model.fit(rec)
    assert model.dt_ == 0.5
    obj = BenchmarkData(u[1000:], y[1000:])
    assert Record.from_data(obj).init_window == 7
    score_obj = model.score(obj)  # its init window and y
    score_rec = model.score(Record.from_data(obj))
    assert score_obj == score_rec > 0.9
    with pytest.raises(DataError, match="score needs the measured outputs"):
        model.score(u[1000:])
    with pytest.raises(DataError, match="whole number of samples"):
        model.simulate(u[1000:], y=y[1000:], init_window=4.7)


def test_a_latent_run_checks_its_input_width_and_times_against_the_system(latent):
    """An input of the wrong width is refused, not reshaped into a longer record; the
    times, where given, must be one per input row."""
    system = latent[0].system_
    u = np.zeros((800, 2))
    with pytest.raises(ti.DataError, match="Expected 1 input column"):
        system.simulate(u)
    with pytest.raises(ti.DataError, match="t has 799 samples but u has 800"):
        system.simulate(np.zeros((800, 1)), t=np.arange(799.0))
    assert system.simulate(np.zeros((800, 1)), t=np.arange(800.0)).t[-1] == 799.0
    u1, y1 = np.zeros((800, 1)), np.zeros((800, 1))
    with pytest.raises(ti.DataError, match="whole number of samples, got 4.7"):
        system.simulate(u1, y=y1, init_window=4.7)  # never truncated to 4


@pytest.mark.parametrize(
    ("x0", "message"),
    [
        ([np.nan, 0.0], r"x0: state 'x1' is nan; an operating point is finite"),
        ([0.0, np.inf], r"x0: state 'x2' is inf"),
        ([1j, 0.0], r"x0 must be real numbers"),
        (["a", 0.0], r"x0 must be 2 state value\(s\)"),
        ([1e300, 0.0], r"not finite \(A overflows\): the operating point is far beyond"),
        ([0.1, 0.2, 0.3], r"Expected 2 state value\(s\) in x0, got 3"),
    ],
)
def test_an_operating_point_is_checked_at_the_systems_door(measured, x0, message):
    """A NaN, infinite, complex or 1e300 operating point: one line naming it, never NaN
    matrices (the CLI's --at was checked; the API was not)."""
    system = measured[0].system_
    with pytest.raises(ti.DataError, match=message):
        system.linearize(x0=x0)


def test_an_input_operating_point_is_checked_by_name(latent):
    system = latent[0].system_
    with pytest.raises(ti.DataError, match=r"u0: input 'u' is nan"):
        system.linearize(u0=[np.nan])
    with pytest.raises(ti.DataError, match=r"u0: input 'u' is nan"):
        system.rest_state([np.nan])
