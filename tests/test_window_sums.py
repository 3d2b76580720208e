"""The simulation-error fit on Gauss-Newton sums: chunked in process, and on a Dask cluster."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import taylorid as ti
import taylorid.simulation._sums as sums_mod
from taylorid import Record
from taylorid.dynamics import StateSpaceStructure, make_windows, window_residuals
from taylorid.latent._stages import optimiser_bytes
from taylorid.latent._taylor import state_space_bases
from taylorid.simulation._sums import WindowSums, chunk_windows, windows_per_chunk
from taylorid.solvers._lm import levenberg_marquardt, levenberg_marquardt_sums


def _structure(taylor_degrees: tuple[int, ...]) -> StateSpaceStructure:
    """Two states, one input, one output, every coefficient free."""
    lib_f, lib_g = state_space_bases(2, 1, taylor_degrees, False, None, True, False)
    F, G = np.zeros((2, lib_f.n_output_features_)), np.zeros((1, lib_g.n_output_features_))
    free_f, free_g = np.ones_like(F, dtype=bool), np.ones_like(G, dtype=bool)
    return StateSpaceStructure(2, 1, 1, lib_f, lib_g, F, G, free_f, free_g)


@pytest.fixture(scope="module")
def problem():
    """A 2-state cubic structure, random parameters near a stable linear model, and the
    windows of a 3,000-sample record."""
    rng = np.random.default_rng(3)
    form = _structure((2, 3))
    theta = 0.01 * rng.normal(size=form.n_params)
    K = 3000
    u = rng.normal(size=(K, 1))
    y = np.cumsum(rng.normal(size=(K, 1)), axis=0) * 0.01
    xs = 0.1 * rng.normal(size=(K, 2))
    win = make_windows([Record(u=u, y=y, x=xs)], 120, 20)
    return form, theta, win


def test_chunked_sums_equal_the_whole_jacobians(problem, monkeypatch):
    form, theta, win = problem
    r, J = window_residuals(form, theta, win, 1e3, True)
    monkeypatch.setattr(sums_mod, "CHUNK_BYTES", 8 * 120 * form.n_params * 7)  # 7 windows each
    s = WindowSums(form, win, 1e3)
    assert s.n_chunks == -(-len(win.x0) // 7) and s.n_chunks > 3
    rr, H, g = s(theta, True)
    np.testing.assert_allclose(H, J.T @ J, rtol=1e-10, atol=1e-12 * np.abs(H).max())
    np.testing.assert_allclose(g, J.T @ r, rtol=1e-10, atol=1e-12 * np.abs(g).max())
    assert rr == pytest.approx(r @ r, rel=1e-12)
    assert s(theta, False)[1] is None and s(theta, False)[0] == pytest.approx(rr, rel=1e-12)
    assert s.mse(theta) == pytest.approx(r @ r / len(r), rel=1e-12)


def test_refreshing_chunks_equals_refreshing_the_whole(problem, monkeypatch):
    from taylorid.simulation._windows import refresh_initial_states

    form, theta, win = problem
    whole = refresh_initial_states(form, theta, win, 1e3)
    monkeypatch.setattr(sums_mod, "CHUNK_BYTES", 8 * 120 * form.n_params * 5)
    s = WindowSums(form, win, 1e3)
    s.refresh(theta)
    np.testing.assert_allclose(np.vstack([c.x0 for c in s._chunks]), whole.x0, rtol=1e-12)


def test_a_diverging_trial_costs_infinity_not_nan(problem):
    form, theta, win = problem
    wild = theta + 50.0
    rr = WindowSums(form, win, np.inf)(wild, False)[0]
    assert rr == np.inf


def test_chunks_are_bounded_and_the_budget_no_longer_grows_with_the_jacobian():
    assert windows_per_chunk(200, 1, 50) * 8 * 200 * 50 <= sums_mod.CHUNK_BYTES
    assert windows_per_chunk(10**6, 3, 10**4) == 1  # never zero windows
    # 10^7 samples in windows of 200: the Jacobian would be 8 * 1.2e7 * 50 bytes (4.5 GiB),
    # the budget counts one chunk of it and the windows' data
    B = 10**7 // 180
    need = optimiser_bytes(B, 200, 2, 1, 1, 50)
    assert need < 0.7 * 2**30
    assert need > 8 * B * 200 * 2  # the windows' inputs and outputs are counted
    win = make_windows(
        [Record(u=np.zeros((1000, 1)), y=np.zeros((1000, 1)), x=np.zeros((1000, 2)))], 50, 10
    )
    assert sum(len(c.x0) for c in chunk_windows(win, 4)) == len(win.x0)


def test_the_sums_optimiser_is_the_residual_optimiser():
    """`levenberg_marquardt` is `levenberg_marquardt_sums` on r'r, J'J and J'r: the same
    iterates to the last bit."""
    t = np.linspace(0, 1, 80)
    y = 1.5 * np.exp(-2.0 * t) + 0.3 * np.sin(5 * t)

    def fun(th, jac):
        e = np.exp(-th[1] * t)
        r = th[0] * e + th[2] * np.sin(5 * t) - y
        return r, (np.column_stack([e, -th[0] * t * e, np.sin(5 * t)]) if jac else None)

    def sums(th, jac):
        r, J = fun(th, jac)
        return (r @ r, J.T @ J, J.T @ r) if jac else (r @ r, None, None)

    a, ta = levenberg_marquardt(fun, np.ones(3), ridge=np.full(3, 1e-3))
    b, tb = levenberg_marquardt_sums(sums, np.ones(3), ridge=np.full(3, 1e-3))
    np.testing.assert_array_equal(a, b)
    assert ta.cost == tb.cost
    np.testing.assert_allclose(a, [1.5, 2.0, 0.3], atol=1e-3)


def _record(duffing_map, K=3000, seed=5):
    rng = np.random.default_rng(seed)
    u = rng.normal(size=K)
    return u, duffing_map(0.5 * u) + 0.003 * rng.normal(size=K)


def _fit(u, y):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ti.TaylorIOModel(n_states=2, degrees=(1, 2, 3), branches=None, max_iter=20).fit(u, y)


def test_a_fit_over_many_chunks_is_the_fit_over_one(duffing_map, monkeypatch):
    u, y = _record(duffing_map)
    one = _fit(u, y)
    monkeypatch.setattr(sums_mod, "CHUNK_BYTES", 1 << 14)
    many = _fit(u, y)
    stages = many.diagnostics_["candidates"]["taylor"]["stages"]
    assert stages[0]["chunks"] > 5 and stages[-1]["chunks"] == stages[-1]["windows"]
    assert one.diagnostics_["candidates"]["taylor"]["stages"][-1]["chunks"] == 1
    assert many.diagnostics_["held_out_mse"] == pytest.approx(
        one.diagnostics_["held_out_mse"], rel=1e-6
    )
    np.testing.assert_allclose(
        many.simulate(u[:500]).y, one.simulate(u[:500]).y, rtol=1e-5, atol=1e-6
    )


def test_dask_arrays_fit_on_the_local_cluster_as_in_process(duffing_map, monkeypatch):
    da = pytest.importorskip("dask.array")
    from dask.distributed import Client, LocalCluster

    u, y = _record(duffing_map)
    ref = _fit(u, y)
    assert ref.diagnostics_["window_sums"] == "this process"
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        with Client(cluster):
            dist = _fit(da.from_array(u, chunks=1000), da.from_array(y, chunks=1000))
            monkeypatch.setattr(sums_mod, "CLUSTER_CHUNK_BYTES", 1 << 16)  # 3 windows a chunk
            s = WindowSums(*_small_problem(), client=Client.current())
            _, H, g = s(np.zeros(s.form.n_params), True)
    assert s.n_chunks >= 5
    assert "2 workers" in dist.diagnostics_["window_sums"]
    for stage in dist.diagnostics_["candidates"]["taylor"]["stages"]:  # two a worker at least
        assert stage["chunks"] >= min(4, stage["windows"])
    assert dist.diagnostics_["held_out_mse"] == pytest.approx(
        ref.diagnostics_["held_out_mse"], rel=1e-9
    )
    np.testing.assert_allclose(dist.simulate(u[:500]).y, ref.simulate(u[:500]).y, rtol=1e-8)
    form, win, bound = _small_problem()
    r, J = window_residuals(form, np.zeros(form.n_params), win, bound, True)
    np.testing.assert_allclose(H, J.T @ J, rtol=1e-10, atol=1e-12 * np.abs(H).max())
    np.testing.assert_allclose(g, J.T @ r, rtol=1e-10, atol=1e-12)


def _small_problem():
    rng = np.random.default_rng(8)
    form = _structure((2,))
    K = 2000
    win = make_windows(
        [Record(u=rng.normal(size=(K, 1)), y=rng.normal(size=(K, 1)), x=rng.normal(size=(K, 2)))],
        100,
        10,
    )
    return form, win, 1e3


def test_a_long_records_start_reads_its_first_samples_and_keeps_short_pieces_whole():
    from taylorid.latent._stages import START_SAMPLES, start_excerpt

    def piece(K, r):
        return Record(u=np.arange(K)[:, None], y=np.arange(K)[:, None], span=slice(100, 100 + K),
                      source=r)  # fmt: skip

    est = [piece(500, 0), piece(10**7, 1), piece(3 * 10**6, 2)]
    head = start_excerpt(est)
    assert [e.n_samples for e in head] == [500, 99_750, 99_750]
    assert sum(e.n_samples for e in head) == START_SAMPLES
    assert head[1].span == slice(100, 100 + 99_750) and head[1].y[-1, 0] == 99_749
    assert start_excerpt(est[:1]) is not None and start_excerpt(est[:1])[0].n_samples == 500


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
@pytest.mark.parametrize("jac", [False, True])
def test_a_trial_past_its_threshold_stops_and_one_below_is_the_same_to_the_bit(
    problem, kernel, jac, monkeypatch
):
    """`window_residuals` with ``above``: None once the batches' squared residuals pass it
    (after the first batch when that one already does), else the one-pass residuals and
    Jacobian, equal to the bit."""
    import taylorid.simulation._windows as windows_mod
    from taylorid.simulation._kernels import use_kernel

    if kernel == "numba":
        pytest.importorskip("numba", reason="the compiled kernel needs numba (taylorid[fast])")
    form, theta, win = problem
    calls = []
    real = windows_mod.simulate_windows

    def counted(*a, **k):
        calls.append(len(a[2]))
        return real(*a, **k)

    with use_kernel(kernel):
        r, J = window_residuals(form, theta, win, 1e3, jac)
        rr = float(r @ r)
        same = window_residuals(form, theta, win, 1e3, jac, above=rr * (1 + 1e-9))
        monkeypatch.setattr(windows_mod, "simulate_windows", counted)
        stopped = window_residuals(form, theta, win, 1e3, jac, above=1e-3 * rr)
    np.testing.assert_array_equal(same[0], r)
    if jac:
        np.testing.assert_array_equal(same[1], J)
    else:
        assert same[1] is None
    assert stopped is None
    assert len(calls) == 1 and calls[0] < len(win.x0) / 8  # the first batch told it


def test_a_trial_that_diverges_stops_and_window_sums_add_the_threshold_over_chunks(
    problem, monkeypatch
):
    form, theta, win = problem
    assert window_residuals(form, theta + 50.0, win, np.inf, False, above=1e300) is None
    whole = WindowSums(form, win, 1e3)(theta, True)
    monkeypatch.setattr(sums_mod, "CHUNK_BYTES", 8 * 120 * form.n_params * 7)  # 7 windows each
    s = WindowSums(form, win, 1e3)
    rr, H, g = s(theta, True, above=whole[0] * (1 + 1e-9))
    assert rr == pytest.approx(whole[0], rel=1e-12) and H is not None
    np.testing.assert_allclose(H, whole[1], rtol=1e-10, atol=1e-12 * np.abs(H).max())
    np.testing.assert_allclose(g, whole[2], rtol=1e-10, atol=1e-12 * np.abs(g).max())
    # a threshold the first chunks stay under and the sum passes: found out at a later chunk
    assert s(theta, True, above=0.9 * whole[0]) == (np.inf, None, None)
    assert s(theta, False, above=0.9 * whole[0]) == (np.inf, None, None)


def test_trials_that_stop_early_give_the_same_iterates_to_the_bit(problem):
    """Levenberg-Marquardt with ``stops_early``: the same accepted steps, costs and
    parameters, with rejected trials cut short."""
    form, theta, win = problem
    s = WindowSums(form, win, 1e3)
    seen = {"stopped": 0}

    def sums(th, jac, above=None):
        out = s(th, jac, above)
        seen["stopped"] += out[0] == np.inf
        return out

    a, ta = levenberg_marquardt_sums(s, theta, max_iter=25, ridge=np.full(len(theta), 1e-3))
    b, tb = levenberg_marquardt_sums(
        sums, theta, max_iter=25, ridge=np.full(len(theta), 1e-3), stops_early=True
    )
    np.testing.assert_array_equal(a, b)
    assert ta.cost == tb.cost and len(ta.cost) > 10
    assert seen["stopped"] > 0  # some trials were rejected, and stopped


def test_the_jacobian_schedule_carries_where_it_is_expected_to_save_and_changes_nothing(problem):
    from taylorid.solvers._lm import JacobianSchedule

    sched = JacobianSchedule()
    assert sched.carry()  # nothing measured yet: carry, as a small model wants
    for _ in range(10):
        sched.timed(True, 0.150)
        sched.timed(False, 0.025)  # a Jacobian costs six passes ...
    for accepted in [True] * 6 + [False] * 4:
        sched.first_trial(accepted)
    assert not sched.carry()  # ... and 4 in 10 first trials fail: 0.58 < 1 - 1/6
    for _ in range(20):
        sched.first_trial(True)
    assert sched.carry()  # 27 of 32 accepted: 0.85 > 0.83
    form, theta, win = problem
    s = WindowSums(form, win, 1e3)

    class Never(JacobianSchedule):
        def carry(self) -> bool:
            return False

    a, ta = levenberg_marquardt_sums(s, theta, max_iter=20, stops_early=True)
    b, tb = levenberg_marquardt_sums(s, theta, max_iter=20, stops_early=True, schedule=Never())
    np.testing.assert_array_equal(a, b)
    assert ta.cost == tb.cost
    assert tb.jacobians == len(tb.cost)  # the start's, then one after each accepted trial
