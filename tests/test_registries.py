"""One contract test per extension point: every registered term kind, solver, reader and
model kind keeps its contract, and a new one registers in one call."""

import numpy as np
import pytest

import taylorid as ti
from taylorid.basis import get_term_kind, list_term_kinds, register_term_kind
from taylorid.files import list_readers, model_kinds, read_table, register_reader
from taylorid.files._readers import Table


@pytest.mark.parametrize("kind", list_term_kinds())
def test_every_term_kind_has_its_exact_derivative(kind):
    """The derivative each kind registers is the true one (central differences, off kinks)."""
    spec = get_term_kind(kind)
    v = np.linspace(-2.0, 2.0, 41)
    v = v[np.abs(v) > 0.05]  # away from the kinks of sign and abs
    h = 1e-6
    fd = (spec.value(v + h, 0.7) - spec.value(v - h, 0.7)) / (2 * h)
    np.testing.assert_allclose(spec.derivative(v, 0.7), fd, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("kind", list_term_kinds())
def test_every_term_kind_fits_saves_and_loads(kind, tmp_path):
    """A model with the term is fitted, saved and read back with the same predictions."""
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, size=(400, 2))
    term = ti.Term(kind, 1, 0.5)
    x_dot = np.column_stack([x[:, 1], -x[:, 0] + 0.3 * term(x)])
    model = ti.TaylorModel(degrees=(1,), extra_terms=[term]).fit(x, x_dot=x_dot)
    np.testing.assert_allclose(model.coef_[1, -1], 0.3, atol=1e-8)
    path = tmp_path / "m.json"
    ti.save_model(model, path)
    np.testing.assert_allclose(ti.load_model(path).predict(x), model.predict(x), atol=1e-12)


def test_a_new_term_kind_is_one_registration(tmp_path, duffing_map, monkeypatch):
    import taylorid.basis._terms as terms

    monkeypatch.setattr(terms, "_KINDS", terms._KINDS.copy())  # registered for this test only
    register_term_kind(
        "cube_root", lambda v, s: np.cbrt(v / s), lambda v, s: 1 / (3 * s * np.cbrt(v / s) ** 2)
    )
    assert "cube_root" in ti.list_term_kinds()
    term = ti.Term("cube_root", 0, 2.0)
    assert term.label(["a"]) == "cube_root(a/2)"
    # the input-output estimator takes it too, and saves it
    u = 0.3 * np.random.default_rng(1).normal(size=1200)
    y = duffing_map(u)
    model = ti.TaylorIOModel(
        n_states=2, degrees=(1, 3), extra_terms=[ti.Term("tanh", 0, 0.5)], max_iter=3
    ).fit(u, y)
    assert "tanh(x1/0.5)" in model.feature_names_
    path = tmp_path / "io.json"
    ti.save_model(model, path)
    back = ti.load_model(path)
    np.testing.assert_array_equal(back.predict(u[:300], y[:300], init_window=5),
                                  model.predict(u[:300], y[:300], init_window=5))  # fmt: skip


@pytest.mark.parametrize("name", ti.list_solvers())
def test_every_solver_recovers_a_linear_system(name):
    rng = np.random.default_rng(3)
    x = rng.normal(size=(300, 2))
    x_dot = x @ np.array([[0.0, -1.0], [1.0, -0.2]])
    model = ti.TaylorModel(degrees=(1,), solver=name).fit(x, x_dot=x_dot)
    np.testing.assert_allclose(model.coef_, [[0.0, 1.0], [-1.0, -0.2]], atol=1e-6)
    assert isinstance(ti.get_solver(name), ti.Solver)


def test_a_solver_registers_by_name(monkeypatch):
    import taylorid.solvers._solvers as solvers

    monkeypatch.setattr(solvers, "_SOLVERS", solvers._SOLVERS.copy())

    class Halved(ti.LeastSquares):
        pass

    ti.register_solver("halved-test", Halved)
    assert isinstance(ti.get_solver("halved-test"), Halved)
    with pytest.raises(TypeError, match="Solver subclass"):
        ti.register_solver("bad", dict)


def _write(suffix, path, names, data):
    if suffix in (".csv", ".txt", ".dat"):
        sep = "," if suffix == ".csv" else " "
        path.write_text(
            sep.join(names) + "\n" + "\n".join(sep.join(repr(float(v)) for v in r) for r in data)
        )
    elif suffix == ".tsv":
        path.write_text(
            "\t".join(names) + "\n" + "\n".join("\t".join(repr(float(v)) for v in r) for r in data)
        )
    elif suffix == ".npz":
        np.savez(path, **{n: data[:, i] for i, n in enumerate(names)})
    elif suffix == ".mat":
        from scipy.io import savemat

        savemat(path, {n: data[:, i] for i, n in enumerate(names)})
    elif suffix == ".parquet":
        import pandas as pd

        pd.DataFrame(data, columns=names).to_parquet(path)


@pytest.mark.parametrize("suffix", list_readers())
def test_every_reader_reads_named_columns(suffix, tmp_path):
    data = np.column_stack([np.arange(5) * 0.1, np.sin(np.arange(5))])
    path = tmp_path / f"log{suffix}"
    _write(suffix, path, ["t", "x"], data)
    tab = read_table(path)
    cols, names = tab.columns(["t", "x"])
    assert names == ["t", "x"]
    np.testing.assert_allclose(cols, data)


def test_a_reader_registers_by_suffix(tmp_path, monkeypatch):
    import taylorid.files._readers as readers

    monkeypatch.setattr(readers, "_READERS", readers._READERS.copy())

    def read_pairs(path):
        rows = [tuple(map(float, line.split(":"))) for line in path.read_text().split()]
        return Table(["a", "b"], np.array(rows), path)

    register_reader(".pairs", read_pairs)
    p = tmp_path / "d.pairs"
    p.write_text("1:2\n3:4\n")
    assert read_table(p).columns(["b"])[0].ravel().tolist() == [2.0, 4.0]
    with pytest.raises(ValueError, match="starts with '.'"):
        register_reader("pairs", read_pairs)


def test_every_model_kind_is_an_estimator_with_its_file_kind():
    kinds = model_kinds()
    assert kinds == {"state": ti.TaylorModel, "io": ti.TaylorIOModel}
    for kind, cls in kinds.items():
        assert cls.file_kind == kind and hasattr(cls, "from_dict") and hasattr(cls, "save")
