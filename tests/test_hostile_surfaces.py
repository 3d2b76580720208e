"""Careless and hostile input on the newer surfaces: `Record.from_data`, the registries,
the system's door and the parts of a model file around the model. One test per cause;
each asserts the line a user reads."""

import json

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import taylorid as ti
from taylorid.basis import unregister_term_kind
from taylorid.exceptions import DataError, ModelFileError
from taylorid.files import model_kinds, read_table, register_model_kind, register_reader
from taylorid.simulation import Record
from taylorid.solvers import register_solver
from taylorid.structures import register_structure


# ------------------------------------------------------------ Record.from_data: type first
def _frame(n=6):
    return pd.DataFrame({"u": np.linspace(0, 1, n), "y": np.linspace(1, 0, n) ** 2})


def test_a_frame_with_columns_u_and_y_is_a_frame_not_an_io_object():
    frame = _frame().assign(drive=np.arange(6.0))
    r = Record.from_data(frame, inputs=["drive"], outputs=["y"])
    np.testing.assert_array_equal(r.u.ravel(), np.arange(6.0))
    assert (r.input_names, r.output_names) == (("drive",), ("y",))
    with pytest.raises(DataError, match="no input column 'volts'; its columns are"):
        Record.from_data(frame, inputs=["volts"], outputs=["y"])


def test_repeated_columns_are_refused_not_read_as_several():
    twice = pd.DataFrame(np.ones((4, 3)), columns=["a", "a", "b"])
    with pytest.raises(DataError, match="2 columns named 'a' \\(positions 0, 1\\)"):
        Record.from_data(twice, inputs=["a"], outputs=["b"])
    with pytest.raises(DataError, match="column name 'a' repeats"):
        Record.from_data(twice[["a", "b"]], np.ones(4))
    with pytest.raises(DataError, match="input column 'u' is named twice"):
        Record.from_data(_frame(), inputs=["u", "u"], outputs=["y"])


@pytest.mark.parametrize(
    "column, what",
    [
        (pd.date_range("2026-01-01", periods=6, freq="s"), "date-times"),
        (pd.to_timedelta(np.arange(6), unit="s"), "time differences"),
    ],
)
def test_date_time_columns_are_refused_as_signals(column, what):
    frame = _frame().assign(stamp=column)
    with pytest.raises(DataError, match=f"column 'stamp' holds {what}, not a signal"):
        Record.from_data(frame, inputs=["stamp"], outputs=["y"])


def test_a_text_cell_is_named_by_column_and_row_and_digit_separators_are_not_numbers():
    frame = _frame().astype(object)
    frame.loc[3, "y"] = "1_0"
    with pytest.raises(DataError, match="column 'y' is not numeric: row 3 holds '1_0'"):
        Record.from_data(frame, inputs=["u"], outputs=["y"])
    with pytest.raises(DataError, match="row 1, column 0 holds 'x'"):
        Record.from_data([[1.0], ["x"]], [1.0, 2.0])


def test_the_frames_names_reach_the_fitted_model_and_its_messages(duffing_map):
    u = 0.4 * np.random.default_rng(0).normal(size=600)
    frame = pd.DataFrame({"drive": u, "angle": duffing_map(u)})
    record = Record.from_data(frame, inputs=["drive"], outputs=["angle"])
    model = ti.TaylorIOModel(n_states=2, degrees=(1,), max_iter=2).fit(record)
    assert model.input_names_ == ["drive"] and model.output_names_ == ["angle"]
    bad = frame.assign(angle=frame["angle"].where(frame.index != 7))
    with pytest.raises(DataError, match="column 'angle' \\(index 0\\), first at row 7"):
        ti.TaylorIOModel(n_states=2).fit(Record.from_data(bad, inputs=["drive"], outputs=["angle"]))


# ------------------------------------------------------------ registries with contracts
def _square(v, s):
    return (v / s) ** 2


def _dsquare(v, s):
    return 2 * v / s**2


def test_a_built_in_term_kind_is_replaced_only_on_purpose_and_files_record_it(tmp_path):
    with pytest.raises(ValueError, match="'tanh' is built in; pass replace=True"):
        ti.register_term_kind("tanh", _square, _dsquare)
    x = np.random.default_rng(0).uniform(-1, 1, (200, 2))
    term = ti.Term("tanh", 1, 0.5)
    model = ti.TaylorModel(degrees=(1,), extra_terms=[term]).fit(
        x, x_dot=np.column_stack([x[:, 1], -x[:, 0] + 0.3 * term(x)])
    )
    saved_builtin, saved_replaced = tmp_path / "builtin.json", tmp_path / "replaced.json"
    ti.save_model(model, saved_builtin)
    ti.register_term_kind("tanh", _square, _dsquare, replace=True)
    try:
        with pytest.raises(ModelFileError, match="'tanh' was built in when it was saved, but here"):
            ti.load_model(saved_builtin)
        ti.save_model(model, saved_replaced)
        recorded = json.loads(saved_replaced.read_text())["replaced"]["term kind"]["tanh"]
        assert "_square" in recorded and "_dsquare" in recorded
        ti.load_model(saved_replaced)  # the same replacement reads it
    finally:
        unregister_term_kind("tanh")
    assert float(ti.Term("tanh", 0, 1.0)(np.array([[0.5]]))[0]) == pytest.approx(np.tanh(0.5))
    ti.load_model(saved_builtin)
    with pytest.raises(ModelFileError, match="was replaced by .*_square.* here it is built in"):
        ti.load_model(saved_replaced)


@pytest.mark.parametrize(
    "value, message",
    [
        (lambda v, s: 1.0, "must return a real array of v's shape"),
        (lambda v: v, "fails on a probe array"),
        (lambda v, s: v.astype(complex), "must return a real array"),
        ("tanh", "must be callables"),
    ],
)
def test_a_term_kind_is_probed_when_it_is_registered(value, message):
    with pytest.raises(TypeError, match=message):
        ti.register_term_kind("probe_kind", value, lambda v, s: v)
    assert "probe_kind" not in ti.list_term_kinds()


def test_a_model_kind_without_from_dict_cannot_replace_the_io_reader():
    class Half:
        file_kind = "io"

        def save(self, path): ...

    with pytest.raises(ValueError, match="model kind 'io' is built in"):
        register_model_kind("io", Half)
    with pytest.raises(TypeError, match="lacks from_dict, to_dict"):
        register_model_kind("io", Half, replace=True)
    assert model_kinds()["io"] is ti.TaylorIOModel


def test_a_reader_that_returns_no_table_is_one_line(tmp_path):
    import taylorid.files._readers as readers

    with pytest.raises(TypeError, match="must take one argument, the path"):
        register_reader(".odd", lambda: None)
    register_reader(".odd", lambda path: 42)
    try:
        (tmp_path / "d.odd").write_text("1 2\n")
        with pytest.raises(DataError, match="reader registered for '.odd' returned int, not a Tab"):
            read_table(tmp_path / "d.odd")
    finally:
        readers.unregister_reader(".odd")
    assert ".odd" not in ti.list_readers()


def test_solvers_and_structures_refuse_hostile_registrations():
    class Needy(ti.solvers.Ridge):
        def __init__(self, must):
            super().__init__()

    with pytest.raises(ValueError, match="solver 'lstsq' is built in"):
        register_solver("lstsq", Needy)
    with pytest.raises(TypeError, match="must build from its defaults"):
        register_solver("needy", Needy)
    with pytest.raises(ValueError, match="structure kind 'lagged' is built in"):
        register_structure("lagged", object)


# ------------------------------------------------------------ the file around the model
@pytest.fixture(scope="module")
def io_file(tmp_path_factory, duffing_map):
    u = 0.4 * np.random.default_rng(1).normal(size=600)
    model = ti.TaylorIOModel(n_states=2, degrees=(1,), max_iter=2).fit(u, duffing_map(u))
    path = tmp_path_factory.mktemp("io") / "io.json"
    ti.save_model(model, path)
    return path, u


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("held_out_mse", [], "diagnostics.held_out_mse must be a number of 0 or more"),
        ("held_out_mse", -1.0, "diagnostics.held_out_mse must be a number"),
        ("selection", "x", "diagnostics.selection must be an object"),
        ("fit_seconds", True, "diagnostics.fit_seconds must be a number"),
        ("n_parameters", 2.5, "diagnostics.n_parameters must be a whole number"),
    ],
)
def test_the_diagnostics_commands_read_are_checked_at_load(
    io_file, tmp_path, field, value, message
):
    doc = json.loads(io_file[0].read_text())
    doc["diagnostics"][field] = value
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(ModelFileError, match=message):
        ti.load_model(bad)


def _nested(depth):
    v = [1]
    for _ in range(depth):
        v = [v]
    return v


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d.update(diagnostics=[]), "'diagnostics' must be an object"),
        (lambda d: d.update(provenance={"columns": {"inputs": "u"}}), "must be a list of column"),
        (lambda d: d.update(provenance={"columns": {"inputs": ["a\nb"]}}), "inputs\\[0\\]"),
        (lambda d: d.update(provenance={"columns": {"time": 3}}), "columns.time must be a col"),
        (lambda d: d["diagnostics"].update(deep=_nested(20)), "nested deeper"),
    ],
)  # fmt: skip
def test_the_provenance_and_the_envelope_are_checked_at_load(io_file, tmp_path, change, message):
    doc = json.loads(io_file[0].read_text())
    change(doc)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(ModelFileError, match=message):
        ti.load_model(bad)


# ------------------------------------------------------------ the system's door and the CLI
def test_a_discrete_system_without_a_sample_time_is_not_labelled_continuous():
    x = np.empty((300, 1))
    x[0] = 0.9
    for k in range(299):
        x[k + 1] = 0.5 * x[k] + 0.1 * x[k] ** 3
    model = ti.TaylorModel(degrees=(1, 3), time="discrete").fit(x)
    lin = model.system_.linearize(np.zeros(1))
    assert lin.time == "discrete" and lin.dt is None
    np.testing.assert_allclose(lin.A, [[0.5]], atol=1e-8)


def test_to_control_refuses_a_name_python_control_could_not_take():
    u = np.random.default_rng(0).normal(size=300)
    y = np.convolve(u, [0.0, 0.5, 0.25])[:300]
    system = ti.TaylorIOModel(n_states=2, degrees=(1,), max_iter=2).fit(u, y).system_
    with pytest.raises(DataError, match="to_control: the system's name 3 must be a non-empty"):
        system.to_control(name=3)


def test_zero_width_outputs_and_states_are_one_line():
    u = np.random.default_rng(0).normal(size=300)
    with pytest.raises(DataError, match="y has no columns; it needs at least 1"):
        ti.TaylorIOModel(n_states=1).fit(u, np.zeros((300, 0)))
    with pytest.raises(DataError, match="x has no columns; it needs at least 1"):
        ti.TaylorModel().fit(np.zeros((100, 0)), x_dot=np.zeros((100, 0)))


def test_messages_on_the_run_paths_name_the_models_columns(duffing_map):
    u = 0.4 * np.random.default_rng(2).normal(size=600)
    y = duffing_map(u)
    model = ti.TaylorIOModel(n_states=2, degrees=(1,), max_iter=2).fit(
        u, y, input_names=["volts"], output_names=["angle"]
    )
    bad = u.copy()
    bad[10] = np.nan
    for call in (
        lambda: model.simulate(bad),
        lambda: model.predict(bad, y, horizon=3),
        lambda: model.system_.initial_state(bad, y, 8),
        lambda: model.predict(u, np.where(np.arange(600) == 4, np.inf, y), horizon=2),
    ):
        with pytest.raises(DataError, match="column '(volts|angle)' \\(index 0\\)"):
            call()


def test_one_spike_does_not_set_the_input_scale_and_is_named(duffing_map):
    u = 0.4 * np.random.default_rng(3).normal(size=2000)
    y = duffing_map(u)
    spiked = u.copy()
    spiked[500] = 1e3
    with pytest.warns(ti.exceptions.OutlierWarning, match="1 sample\\(s\\) dominate .* row 500"):
        model = ti.TaylorIOModel(n_states=2, degrees=(1,), max_iter=1).fit(spiked, y)
    assert model.u_std_[0] == pytest.approx(u.std(), rel=0.05)  # the others' deviation
    clean = ti.TaylorIOModel(n_states=2, degrees=(1,), max_iter=1)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", ti.exceptions.OutlierWarning)
        clean.fit(u, y)  # a Gaussian input has no sample that dominates
    assert clean.u_std_[0] == pytest.approx(u.std())


def test_a_sample_a_million_deviations_out_is_refused_by_row(duffing_map):
    u = 0.4 * np.random.default_rng(3).normal(size=2000)
    y = duffing_map(u)
    u[700] = 1e300
    with pytest.raises(DataError, match="Input 'u' holds 1e\\+300 at row 700, .* Remove or repair"):
        ti.TaylorIOModel(n_states=2).fit(u, y)


def test_pulses_on_a_constant_keep_their_own_scale_with_a_warning():
    from taylorid.latent._scales import robust_spread as _robust_spread

    col = np.zeros(5000)
    col[[100, 2500]] = 1.0
    with pytest.warns(ti.exceptions.OutlierWarning, match="the others are constant"):
        assert _robust_spread(col, float(col.std()), "pulse", "Input") is None


def _raised(fn):
    try:
        fn()
    except Exception as exc:  # the exception with its traceback, as main() sees it
        return exc
    raise AssertionError("nothing was raised")


def test_library_errors_are_said_in_the_words_of_the_command_that_ran():
    import math

    from taylorid.cli._app import user_message

    singular = _raised(lambda: np.linalg.inv(np.zeros((2, 2))))
    said = user_message(singular, "linearize")
    assert said.startswith("the linearisation at the operating point failed (LinAlgError: ")
    assert "--at, --u0" in said and "fit" not in said
    assert user_message(singular, "simulate").startswith("the simulation failed")
    domain = _raised(lambda: math.log(-1.0))
    assert user_message(domain, "validate").startswith(
        "the validation failed (ValueError: math domain error)"
    )
    ours = _raised(lambda: ti.TaylorIOModel(n_states=0).fit(np.ones(50), np.ones(50)))
    assert user_message(ours, "fit") == str(ours)  # taylorid's own text, unchanged


def test_poles_without_a_continuous_equivalent_say_so():
    from taylorid.cli.control import _continuous_line, continuous_poles

    poles = np.array([0.0, -0.5, 0.9])
    s, wn, zeta = continuous_poles(poles, 0.1)
    lines = [_continuous_line(*row) for row in zip(poles, s, wn, zeta, strict=True)]
    assert lines[0] == "  pole at z = 0 (a pure delay): no continuous equivalent"
    assert "z = -0.5 on the negative real axis" in lines[1] and "nan" not in " ".join(lines)
    assert "wn 1.05361" in lines[2]


def test_operating_points_on_the_command_line_follow_the_number_rule():
    from taylorid.utils._validation import parse_numbers

    assert parse_numbers(" 1e-3, -2 ", "--u0").tolist() == [0.001, -2.0]
    for text, message in (("1_0", "'1_0' is not a number"), ("0x1f", "is not a number"),
                          ("inf", "finite numbers"), ("1,2", "takes 1 number")):  # fmt: skip
        with pytest.raises(DataError, match=message):
            parse_numbers(text, "--at", 1)


def test_a_text_file_too_short_for_its_basis_is_refused_before_it_is_parsed(tmp_path, monkeypatch):
    import taylorid.files._readers as readers
    from taylorid.cli._state_jobs import fit_state_file

    names = [f"s{i}" for i in range(12)]
    data = tmp_path / "wide.csv"
    rows = np.random.default_rng(0).normal(size=(200, 13))
    np.savetxt(data, rows, delimiter=",", header=",".join(["t", *names]), comments="")
    peek = readers.peek_header(data)
    assert (peek.rows, len(peek.names)) == (200, 13)
    monkeypatch.setattr("taylorid.cli._state_jobs.read_table", _no_parse)
    with pytest.raises(DataError, match="wide.csv has 200 rows for L = 454 unknown coefficients"):
        fit_state_file(data, ti.TaylorModel(degrees=(1, 2, 3)), names, time="t")


# ------------------------------------------------------------ budgets that bound time
def test_a_stage_ends_when_its_rounds_stop_paying_whatever_max_iter_allows(
    duffing_map, monkeypatch
):
    """A noise-free record's held-out error falls a few tenths of a percent a round for as
    long as the budget lasts; the window rule ends the stage after `GAIN_WINDOW` such rounds."""
    import taylorid.latent._stages as stages
    from taylorid.solvers._lm import Trace

    calls = []

    def crawl(win, theta, *, held_out, max_iter, **kwargs):
        calls.append(max_iter)
        val = 1e-6 * (1 - 0.004) ** len(calls)  # 0.4 % a round: above ROUND_GAIN
        trace = Trace(cost=[1.0, 0.9], held_out=[val * 1.01, val], best_iteration=1)
        trace.iterates = [theta, theta]
        return theta, trace

    monkeypatch.setattr(stages, "levenberg_marquardt_sums", crawl)
    u = 0.4 * np.random.default_rng(4).normal(size=600)
    model = ti.TaylorIOModel(n_states=2, degrees=(1,), max_iter=10**9, branches=(),
                             hysteresis=False, prune=False, stress_factor=None)  # fmt: skip
    model.fit(u, duffing_map(u))
    first = model.diagnostics_["stages"][0]
    assert first["rounds"] == stages.GAIN_WINDOW + 1
    assert "rounds lowered the held-out error by less than 2% together" in first["stopped"]


def test_a_stage_estimated_past_two_minutes_is_announced_before_it_starts():
    from taylorid.latent._stages import SLOW_STAGE_SECONDS, stage_seconds

    assert stage_seconds(2000, 1, 64, 100) < 5  # the class tests' size: seconds
    slow = stage_seconds(2000, 12, 7000, 100)  # 12 outputs, 12 states, degree 3
    assert slow > 100 * SLOW_STAGE_SECONDS
    from types import SimpleNamespace

    from taylorid.latent._stages import warn_slow_stage

    diag = {}
    form = SimpleNamespace(n=12, p=12, n_params=7000)
    with pytest.warns(ti.exceptions.BudgetWarning, match="12-state candidate is estimated at"):
        warn_slow_stage(SimpleNamespace(max_iter=10**9), form, 2000, diag)
    assert diag["estimated_stage_seconds"] == [pytest.approx(slow, rel=1e-3)]


# ------------------------------------------------------------ fuzz (seeded, under a minute)
_JUNK = st.recursive(
    st.none() | st.booleans() | st.integers(-5, 10**6) | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner),
    max_leaves=8,
)


def _paths(node, prefix=()):
    """Every key path of a JSON document (dicts and lists)."""
    items = (
        node.items()
        if isinstance(node, dict)
        else enumerate(node)
        if isinstance(node, list)
        else []
    )
    for k, v in items:
        yield (*prefix, k)
        yield from _paths(v, (*prefix, k))


#: Seeded (derandomised) so that CI runs the same cases every time, within seconds.
_FUZZ = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)


def _set(doc, path, value):
    for k in path[:-1]:
        doc = doc[k]
    doc[path[-1]] = value


@_FUZZ
@given(data=st.data())
def test_fuzzed_systems_read_back_or_raise_model_file_error(io_file, data):
    model = ti.load_model(io_file[0])
    d = json.loads(json.dumps(model.system_.to_dict()))
    path = data.draw(st.sampled_from(sorted(_paths(d), key=str)))
    _set(d, path, data.draw(_JUNK))
    try:
        system = ti.TaylorSystem.from_dict(d)
    except ModelFileError:
        return
    sim = system.simulate(io_file[1][:50])
    assert sim.x.shape[1] == system.n_states  # what reads is usable


@_FUZZ
@given(data=st.data())
def test_fuzzed_io_files_load_or_raise_model_file_error(io_file, tmp_path_factory, data):
    doc = json.loads(io_file[0].read_text())
    part = data.draw(st.sampled_from(["diagnostics", "provenance", "model", "replaced"]))
    doc.setdefault(part, {})
    paths = sorted(_paths(doc[part]), key=str)
    if paths and data.draw(st.booleans()):
        _set(doc[part], data.draw(st.sampled_from(paths)), data.draw(_JUNK))
    else:
        doc[part] = data.draw(_JUNK)
    path = tmp_path_factory.mktemp("fz") / "m.json"
    path.write_text(json.dumps(doc))
    try:
        model = ti.load_model(path)
    except ModelFileError:
        return
    u = io_file[1][:80]
    assert np.all(np.isfinite(model.predict(u, model.simulate(u).y, horizon=2)))


_CELL = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-10, 10),
    st.text(alphabet="0123456789.-e_x ", max_size=4),
    st.none(),
    st.booleans(),
)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    rows=st.integers(0, 6),
    names=st.lists(st.sampled_from(["u", "y", "a", "t", ""]), min_size=1, max_size=4),
    data=st.data(),
    pick=st.booleans(),
)
def test_fuzzed_frames_give_a_record_or_a_data_error(rows, names, data, pick):
    cells = [[data.draw(_CELL) for _ in names] for _ in range(rows)]
    frame = pd.DataFrame(cells, columns=names)
    kwargs = {}
    if pick:
        pool = st.lists(st.sampled_from([*names, "zz"]), max_size=2)
        kwargs = {"inputs": data.draw(pool), "outputs": data.draw(pool)}
    try:
        record = Record.from_data(frame, **kwargs)
    except DataError:
        return
    assert np.all(np.isfinite(record.u)) and record.n_samples == rows > 0


def _no_parse(*args, **kwargs):
    raise AssertionError("the file was parsed")


def test_a_misspelt_column_of_a_long_file_is_said_before_it_is_parsed(tmp_path, monkeypatch):
    from taylorid.cli._io_jobs import fit_io_file
    from taylorid.cli._state_jobs import fit_state_file

    data = tmp_path / "log.csv"
    np.savetxt(data, np.ones((50, 3)), delimiter=",", header="t,force,pos", comments="")

    monkeypatch.setattr("taylorid.cli._state_jobs.read_table", _no_parse)
    monkeypatch.setattr("taylorid.cli._io_jobs.read_table", _no_parse)
    with pytest.raises(DataError, match="log.csv has no column 'presure'; its columns are"):
        fit_io_file(data, ["force"], ["presure"], dt=0.1)
    with pytest.raises(DataError, match="log.csv has no column 'tme'"):
        fit_state_file(data, ti.TaylorModel(degrees=(1,)), ["pos"], time="tme")


def test_the_run_commands_check_a_files_columns_before_parsing_it(io_file, tmp_path, monkeypatch):
    from taylorid.cli._io_jobs import predict_io_file, simulate_io_file, validate_io_file

    model = ti.load_model(io_file[0])
    data = tmp_path / "run.csv"
    np.savetxt(data, np.ones((60, 2)), delimiter=",", header="volts,y", comments="")
    monkeypatch.setattr("taylorid.cli._io_jobs.read_table", _no_parse)
    for run in (
        lambda: simulate_io_file(model, data),
        lambda: predict_io_file(model, data, 2),
        lambda: validate_io_file(model, data),
    ):
        with pytest.raises(DataError, match="run.csv has no column 'u'; its columns are"):
            run()


def test_a_derivative_estimator_is_checked_when_it_is_registered():
    from taylorid.differentiation import list_differentiators
    from taylorid.differentiation._estimators import register

    with pytest.raises(ValueError, match="derivative estimator 'fd' is built in"):
        register("fd")(ti.FiniteDifference)
    with pytest.raises(TypeError, match="decorates a Differentiator subclass"):
        register("mine")(dict)
    assert "mine" not in list_differentiators()


def test_an_exact_model_is_not_said_to_lose_to_an_exact_arx():
    """A two-tap FIR: the state model and the ARX both simulate it to rounding (1e-25 and
    1e-31 held-out); that is a tie, not a model worse than its floor."""
    import warnings

    u = np.random.default_rng(0).normal(size=300)
    y = np.convolve(u, [0.0, 0.5, 0.25])[:300]
    with warnings.catch_warnings():
        warnings.simplefilter("error", ti.exceptions.FloorWarning)
        model = ti.TaylorIOModel(n_states=2, degrees=(1,), max_iter=2).fit(u, y)
    floor = model.diagnostics_["floor"]
    assert floor["beaten"] and floor["model"] < 1e-12 and floor["arx"]["held_out_mse"] < 1e-12


def test_the_arx_floor_recovers_an_arx_and_its_filter_run_is_the_step_by_step_one():
    from taylorid.latent._floor import arx_fit, arx_free_run

    rng = np.random.default_rng(0)
    U = rng.normal(size=(400, 2))
    Y = np.zeros((400, 1))
    for k in range(2, 400):
        Y[k] = 1.5 * Y[k - 1] - 0.7 * Y[k - 2] + 0.5 * U[k, 0] - 0.2 * U[k - 1, 1] + 0.1
    theta = arx_fit([Record(u=U[:300], y=Y[:300])], 2, 2)
    np.testing.assert_allclose(theta[:, 0], [1.5, -0.7, 0.5, 0.0, 0.0, -0.2, 0.1], atol=1e-9)
    np.testing.assert_allclose(arx_free_run(theta, U, Y, 2, 2, 10), Y, atol=1e-9)
    two = np.hstack([Y, -Y])  # two outputs run step by step: the same trajectory
    theta2 = arx_fit([Record(u=U[:300], y=two[:300])], 2, 2)
    np.testing.assert_allclose(arx_free_run(theta2, U, two, 2, 2, 10), two, atol=1e-8)
