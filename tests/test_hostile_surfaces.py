"""Careless and hostile input on the newer surfaces: `Record.from_data`, the registries,
the system's door and the parts of a model file around the model. One test per cause;
each asserts the line a user reads."""

import json

import numpy as np
import pandas as pd
import pytest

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
