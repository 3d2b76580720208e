"""The pieces of the input-output selection: held-out blocks, balanced states, stability."""

import warnings

import numpy as np

from taylorid import Record, TaylorIOModel
from taylorid.dynamics import StateSpaceStructure
from taylorid.latent._stages import MAX_GROWTH, local_growth, split_records
from taylorid.latent._taylor import state_space_bases
from taylorid.simulation._linear import LinearStateSpace, balance_states, kalman_smoother


def test_held_out_is_the_tail_and_an_interior_block():
    from taylorid import Record

    U, Y = np.zeros((1000, 1)), np.arange(1000.0)[:, None]
    est, held = split_records([Record(u=U, y=Y)], 0.2)
    assert [e.span for e in est] == [slice(0, 400), slice(500, 900)]
    assert [h.span for h in held] == [slice(400, 500), slice(900, 1000)]
    assert sum(h.n_samples for h in held) == 200
    assert all(np.array_equal(p.y, Y[p.span]) and p.source == 0 for p in est + held)
    est, held = split_records([Record(u=U[:500], y=Y[:500])], 0.2)  # blocks of 50: the tail
    assert [e.span for e in est] == [slice(0, 400)] and [h.span for h in held] == [slice(400, 500)]


def test_balanced_states_are_white_and_the_model_unchanged(rng):
    A = np.array([[0.9, 0.2], [0.0, 0.7]])
    B, C = np.array([[1e4], [1.0]]), np.array([[1e-4, 1.0]])  # states 1e4 apart in scale
    ss = LinearStateSpace(A, B, C, np.zeros((1, 1)), 1e-2 * np.eye(2), 1e-2 * np.eye(1),
                          np.zeros((2, 1)), np.ones(2))  # fmt: skip
    u = rng.normal(size=(3000, 1))
    _, y = ss.simulate(u)
    xs = kalman_smoother(ss, u, y)
    bal, (xb,), _ = balance_states(ss, [xs])
    np.testing.assert_allclose(np.cov(xb, rowvar=False), np.eye(2), atol=1e-9)
    np.testing.assert_allclose(bal.simulate(u)[1], y, rtol=1e-8, atol=1e-8 * np.abs(y).max())
    assert np.abs(bal.B).max() < 1e3 < np.abs(ss.B).max()


def _linear_form(A):
    lib_f, lib_g = state_space_bases(len(A), 1, (), False, None, False, False)
    F = np.hstack([A, np.ones((len(A), 1))])
    G = np.ones((1, len(A)))
    return StateSpaceStructure(len(A), 1, 1, lib_f, lib_g, F, G, np.ones_like(F, bool),
                               np.ones_like(G, bool), feedthrough=False)  # fmt: skip


def test_a_slowly_unstable_candidate_fails_the_growth_test():
    stable, slow = _linear_form(np.diag([0.999, 0.5])), _linear_form(np.diag([1.001, 0.5]))
    x = np.zeros(2)
    assert local_growth(stable, stable.pack(stable.F0, stable.G0), x, 5000) < 1
    # 1.001 ** 5000 is about 150: a drift short windows cannot show, a long record does
    assert local_growth(slow, slow.pack(slow.F0, slow.G0), x, 5000) > MAX_GROWTH


def test_the_lagged_form_has_its_linear_candidate_too(rng):
    u = 0.5 * rng.normal(size=2000)  # bounded also at 1.25 times this input (the stress test)
    y = np.zeros(2000)
    for k in range(2, 2000):
        y[k] = 1.2 * y[k - 1] - 0.5 * y[k - 2] + 0.5 * u[k - 1] - 0.2 * y[k - 1] ** 3
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TaylorIOModel(structure="lagged", lags=(2, 2), max_iter=10).fit(u, y)
    sel = model.diagnostics_["selection"]
    assert set(sel["held_out_mse"]) == {"linear", "taylor"} | {  # and each with branches
        f"{k} + 3 tanh branches" for k in ("linear", "taylor")
    }
    assert sel["chosen"].startswith("taylor")  # the cubic is real (branches may add to it)
    assert sel["held_out_mse"]["taylor"] < 0.01 * sel["held_out_mse"]["linear"]
    assert model.candidates_["linear"].degrees_ == (1,)


def _cubic_form(a, c):
    """``x+ = a x + c x^3 + u``, ``y = x``: bounded for small inputs, escaping for large."""
    lib_f, lib_g = state_space_bases(1, 1, (3,), False, None, False, False)
    names = lib_f.get_feature_names(["x0", "u0"])
    F = np.zeros((1, len(names)))
    F[0, names.index("x0")], F[0, names.index("x0^3")], F[0, names.index("u0")] = a, c, 1.0
    G = np.ones((1, 1))
    return StateSpaceStructure(1, 1, 1, lib_f, lib_g, F, G, np.ones_like(F, bool),
                               np.ones_like(G, bool), feedthrough=False)  # fmt: skip


def test_the_stress_test_judges_each_parameter_vector_once(monkeypatch, rng):
    from types import SimpleNamespace

    from taylorid.latent import _stages

    u = 0.1 * rng.normal(size=(500, 1))
    x = np.zeros((500, 1))
    for k in range(499):
        x[k + 1] = 0.5 * x[k] - 0.1 * x[k] ** 3 + u[k]
    prep = SimpleNamespace(records=[Record(u=u, y=x, x=x)], initial_state=None, stages=[(100, 10)])
    s = SimpleNamespace(stress_factor=1.25)
    calls = []
    real = _stages.simulate_windows
    counted = lambda *a, **k: calls.append(1) or real(*a, **k)  # noqa: E731
    monkeypatch.setattr(_stages, "simulate_windows", counted)
    soft = _cubic_form(0.5, -0.1)
    stress = _stages.StressTest(s, soft, prep)
    th = soft.pack(soft.F0, soft.G0)
    assert stress(th) and stress(th.copy()) and len(calls) == 1  # the second from its cache
    hard = _cubic_form(0.5, 1e4)  # x^3 with a large gain: a finite escape at this input
    assert not _stages.StressTest(s, hard, prep)(hard.pack(hard.F0, hard.G0))


def test_a_stage_ends_after_rounds_that_all_escape(monkeypatch, rng):
    from taylorid.latent import _stages

    monkeypatch.setattr(_stages, "ROUND_GAIN", -np.inf)  # no round ends a stage by its gain
    # ... nor by repeating the last (noise-free data: a good start reaches the rounding
    # floor within a few rounds, and the next would start where it did)
    monkeypatch.setattr(_stages, "_same_states", lambda a, b: False)
    monkeypatch.setattr(_stages.StressTest, "__call__", lambda self, th: False)
    u = rng.normal(size=3000)
    y = np.zeros(3000)
    for k in range(2, 3000):
        y[k] = 1.5 * y[k - 1] - 0.7 * y[k - 2] + u[k - 1]
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        model = TaylorIOModel(n_states=2, degrees=(1,), max_iter=100, patience=100).fit(u, y)
    (stage,) = model.diagnostics_["stages"]  # the long windows' stage is not started
    assert stage["rounds"] == _stages.ESCAPED_ROUNDS and stage["iterations"] < 100
    assert stage["stopped"] == f"{stage['rounds']} rounds in a row escaped in the stress test"
    assert any("No candidate model stays bounded" in str(w.message) for w in seen)


def test_last_bounded_is_the_latest_iterate_that_passes():
    from taylorid.latent._stages import last_bounded

    path = [np.array([float(i)]) for i in range(8)]  # a round: its start, then 7 iterates

    def passes(*ok):
        return lambda th: int(th[0]) in ok

    assert last_bounded(path, passes(0, 3, 5)) == 5  # crossing back and forth: the latest
    assert last_bounded(path, passes(0, 1)) == 1
    assert last_bounded(path, passes(0)) is None  # only the start: robust has it already
    assert last_bounded(path, passes(2, 5)) is None  # the start escaped: earlier rounds left
    assert last_bounded(path[:2], passes(0, 1)) is None


def test_rounds_that_escape_leave_their_last_bounded_iterates_to_choose_from(monkeypatch, rng):
    """Every round's returned parameters fail the stress test, the iterates between pass:
    the refinement returns one of those, better on held-out data than its start (before,
    only each round's end was a fallback, and the start was returned)."""
    from taylorid.latent import _stages

    ends: set[bytes] = set()  # what the rounds returned, where they moved
    real = _stages.levenberg_marquardt_sums

    def recorded(*a, **k):
        theta, trace = real(*a, **k)
        if trace.best_iteration > 0:
            ends.add(theta.tobytes())
        return theta, trace

    monkeypatch.setattr(_stages, "levenberg_marquardt_sums", recorded)
    monkeypatch.setattr(_stages.StressTest, "__call__", lambda self, th: th.tobytes() not in ends)
    u = 0.5 * rng.normal(size=3000)
    y = np.zeros(3000)
    for k in range(2, 3000):
        y[k] = 1.5 * y[k - 1] - 0.7 * y[k - 2] + u[k - 1] - 0.02 * y[k - 1] ** 3
    y += 0.1 * rng.normal(size=3000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TaylorIOModel(n_states=2, degrees=(1, 2, 3), max_iter=30, branches=None,
                              hysteresis=False, prune=False).fit(u, y)  # fmt: skip
    assert model.diagnostics_["selection"]["chosen"] == "taylor"
    stress = model.diagnostics_["stress_test"]
    assert stress["passed"] and stress["chosen_round"] > 0  # not the start ...
    assert model.theta_.tobytes() not in ends  # ... nor a round's end: an iterate between
    # measured 0.00622 against the start's 0.00859
    assert model.diagnostics_["held_out_mse"] < 0.8 * stress["held_out_mse"][0]
