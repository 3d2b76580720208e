"""Streaming and Dask-distributed least squares."""

import warnings

import numpy as np
import pytest

import taylorid.basis._library as basis_mod
from taylorid import (
    DataError,
    IllConditionedWarning,
    LeastSquares,
    MonomialLibrary,
    SingularMatrixError,
    TaylorModel,
    sampling,
)


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    N = 60_000
    z = rng.uniform(-1, 1, (N, 6))
    lib = MonomialLibrary((1, 3)).fit(z)
    coef = rng.standard_normal((5, 62))
    xd = lib.transform(z) @ coef.T + 1e-3 * rng.standard_normal((N, 5))
    return z[:, :5], z[:, 5:], xd, lib


def _reference(theta, b):
    return np.linalg.lstsq(theta, b, rcond=None)[0]


def test_streaming_equals_in_memory_lstsq(data):
    x, u, xd, lib = data
    ref = _reference(lib.transform(np.hstack([x, u])), xd).T
    for chunk in (1000, 7777, 100_000):
        m = TaylorModel().fit(x, u, x_dot=xd, chunk_size=chunk)
        np.testing.assert_allclose(m.coef_, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())
        assert m.diagnostics_["path"] == "normal"  # well conditioned: the syrk fast path


def test_basis_is_never_materialised(data, monkeypatch):
    x, u, xd, _ = data
    rows = []
    orig = basis_mod.MonomialLibrary.transform

    def spy(self, z, out=None):
        rows.append(np.asarray(z).shape[0])
        return orig(self, z, out=out)

    monkeypatch.setattr(basis_mod.MonomialLibrary, "transform", spy)
    TaylorModel().fit(x, u, x_dot=xd, chunk_size=5000)
    assert max(rows) <= 5000 and sum(rows) == len(x)


@pytest.mark.parametrize(("squeeze", "path"), [(3e-2, "normal+refine"), (1e-3, "tsqr")])
def test_ill_conditioned_bases_switch_path_and_keep_accuracy(squeeze, path):
    rng = np.random.default_rng(1)
    N = 20_000
    a = rng.standard_normal(N)
    z = np.column_stack([a, a + squeeze * rng.standard_normal(N), rng.standard_normal(N)])
    theta = MonomialLibrary((1, 3)).fit_transform(z)
    coef = rng.standard_normal(theta.shape[1])
    b = theta @ coef + 1e-6 * rng.standard_normal(N)
    s = LeastSquares()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        got = s.solve(theta, b).ravel()
    d = s.diagnostics_
    assert d["path"] == path
    # The user is told when cond passes the limit (1e10), and only then.
    warned = [w for w in caught if issubclass(w.category, IllConditionedWarning)]
    assert len(warned) == (d["cond"] > 1e10)
    if path == "tsqr":
        assert d["cond"] >= 1e7
    q, r = np.linalg.qr(theta / np.linalg.norm(theta, axis=0))
    ref = np.linalg.solve(r, q.T @ b) / np.linalg.norm(theta, axis=0)
    # as accurate as Householder QR of the whole matrix (forward error ~ cond * eps * ...)
    assert np.max(np.abs(got - ref)) <= 1e3 * np.finfo(float).eps * d["cond"] * np.max(np.abs(ref))
    try:
        plain = LeastSquares(method="normal").solve(theta, b).ravel()
    except SingularMatrixError:  # the normal equations broke down altogether
        return
    assert np.max(np.abs(got - ref)) < np.max(np.abs(plain - ref))  # the switch pays off


def test_qr_method_matches_auto(data):
    x, u, xd, _ = data
    a = TaylorModel().fit(x, u, x_dot=xd)
    q = TaylorModel(solver=LeastSquares(method="qr")).fit(x, u, x_dot=xd)
    np.testing.assert_allclose(q.coef_, a.coef_, rtol=1e-10, atol=1e-12)
    assert q.diagnostics_["path"] == "tsqr"
    np.testing.assert_allclose(q.coef_stderr_, a.coef_stderr_, rtol=1e-6)


def test_dask_threads_and_local_cluster(data):
    da = pytest.importorskip("dask.array")
    from dask.distributed import Client, LocalCluster

    x, u, xd, _ = data
    ref = TaylorModel().fit(x, u, x_dot=xd)
    X, U, XD = (da.from_array(a, chunks=8000) for a in (x, u, xd))
    threaded = TaylorModel().fit(X, U, x_dot=XD)
    np.testing.assert_allclose(threaded.coef_, ref.coef_, rtol=1e-10, atol=1e-12)
    assert threaded.diagnostics_["n_blocks"] == 8
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        with Client(cluster):
            dist = TaylorModel().fit(X, U, x_dot=XD)
    np.testing.assert_allclose(dist.coef_, ref.coef_, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(
        dist.predict(x[:100], u[:100]), ref.predict(x[:100], u[:100]), rtol=1e-9
    )


def test_dask_tasks_build_sub_blocks_in_one_buffer_and_read_the_scale_with_them(data):
    """Chunks larger than a task's sub-block (and a ragged last one) give the in-memory fit."""
    da = pytest.importorskip("dask.array")
    import dask

    from taylorid.solvers.streaming import DaskSource, task_rows

    x, u, xd, _ = data
    assert task_rows(67) == 16_384 and task_rows(20_000) == 256  # a buffer of ~16 MB at most
    ref = TaylorModel().fit(x, u, x_dot=xd)
    X, U, XD = (da.from_array(a, chunks=(35_000, -1)) for a in (x, u, xd))  # 2 sub-blocks each
    for method in ("auto", "qr"):
        with dask.config.set(scheduler="threads"):
            m = TaylorModel(solver=LeastSquares(method=method)).fit(X, U, x_dot=XD)
        np.testing.assert_allclose(m.coef_, ref.coef_, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(m.state_scale_, np.abs(x).max(axis=0))
        assert m.diagnostics_["n_blocks"] == 2
    # A mapping sees every row exactly once, in blocks of at most `rows` rows.
    seen = []
    rows_in = [(dask.delayed(np.arange(n, dtype=float)[:, None]),) for n in (10, 3, 7)]

    def build(buf, col):
        M = buf[: len(col)]
        M[:, :1] = col
        return M

    src = DaskSource(rows_in, build, 1, rows=4, raw_stat=(lambda c: len(c), lambda a, b: a + b))
    with dask.config.set(scheduler="sync"):
        total = src.reduce(lambda M: (seen.append(len(M)), float(M.sum()))[1], lambda a, b: a + b)
    assert total == sum(range(10)) + sum(range(3)) + sum(range(7))
    assert sorted(seen) == [2, 3, 3, 4, 4, 4] and src.raw_stat_result == 20


def test_dask_chunks_without_rows_are_skipped_and_no_rows_at_all_is_a_data_error(data):
    da = pytest.importorskip("dask.array")
    import dask

    x, u, xd, _ = data
    ref = TaylorModel().fit(x, u, x_dot=xd)
    rows = (20_000, 0, 40_000, 0)  # empty chunks, as a filtered dataframe's partitions
    X, U, XD = (da.from_array(a, chunks=(rows, (a.shape[1],))) for a in (x, u, xd))
    with dask.config.set(scheduler="threads"):
        m = TaylorModel().fit(X, U, x_dot=XD)
        np.testing.assert_allclose(m.coef_, ref.coef_, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(m.state_scale_, np.abs(x).max(axis=0))
        with pytest.raises(DataError, match="no rows"):
            TaylorModel().fit(X[:0], U[:0], x_dot=XD[:0])


def test_dask_dataframe_and_gradient():
    dd = pytest.importorskip("dask.dataframe")
    import pandas as pd

    t = np.arange(20_000) * 1e-3
    x = np.column_stack([np.sin(t), np.cos(t)])
    df = dd.from_pandas(pd.DataFrame(x, columns=["p", "v"]), npartitions=4)
    m = TaylorModel(degrees=(1,)).fit(df, t=1e-3)
    assert m.state_names_ == ["p", "v"]
    np.testing.assert_allclose(m.coef_, [[0, 1], [-1, 0]], atol=1e-5)


def test_d_optimal_on_a_million_candidates_in_bounded_memory():
    rng = np.random.default_rng(3)
    z = rng.standard_normal((1_000_000, 4))
    theta = MonomialLibrary((1, 3)).fit_transform(z)
    idx = sampling.d_optimal(theta, max_candidates=100_000)
    assert idx.shape == (theta.shape[1],)
    assert (
        sampling.log10_abs_det(theta, idx)
        > sampling.log10_abs_det(theta, sampling.random(len(theta), theta.shape[1], seed=0)) + 5
    )


def test_fit_stream_from_parquet_row_groups(data, tmp_path):
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    from taylorid.files._readers import parquet_chunks

    x, u, xd, _ = data
    cols = (
        {f"x{i}": x[:, i] for i in range(5)}
        | {"u": u[:, 0]}
        | {f"d{i}": xd[:, i] for i in range(5)}
    )
    pq.write_table(pa.table(cols), tmp_path / "log.parquet", row_group_size=10_000)
    chunks = parquet_chunks(
        tmp_path / "log.parquet",
        [f"x{i}" for i in range(5)],
        ["u"],
        [f"d{i}" for i in range(5)],
        batch_rows=10_000,
    )
    calls = []

    def counted():
        calls.append(1)
        return chunks()

    streamed = TaylorModel().fit_stream(
        counted, state_names=[f"x{i}" for i in range(5)], input_names=["u"]
    )
    ref = TaylorModel().fit(
        x, u, x_dot=xd, state_names=[f"x{i}" for i in range(5)], input_names=["u"]
    )
    np.testing.assert_allclose(streamed.coef_, ref.coef_, rtol=1e-10, atol=1e-12)
    assert streamed.feature_names_ == ref.feature_names_ and len(calls) >= 2
    with pytest.raises(DataError, match="has no column 'nope'"):
        parquet_chunks(tmp_path / "log.parquet", ["nope"])
