"""Classes of systems, not benchmarks: the automatic fit on synthetic records of each class.

Each test builds a record of one class that the tool will meet on real data it
has never seen (a short closed-loop record, ...), fits with the defaults, and
asserts on later data of the same system: the fit never loses to its own
linear model, and beats it where the class is nonlinear.
"""

import warnings

import numpy as np
import pytest

from taylorid import TaylorIOModel, metrics
from taylorid import load_model as ti_load


def _closed_loop(K: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A PI loop around a mass with a cubic spring; the plant input u and measured y.

    ``r`` is a random staircase (a step every 60 samples), ``y`` carries 2 % noise,
    which the controller feeds back into ``u``: the input is correlated with the
    noise, as in every closed-loop record.
    """
    rng = np.random.default_rng(seed)
    r = np.repeat(rng.uniform(-1, 1, K // 60 + 1), 60)[:K]
    x, integ = np.zeros(2), 0.0
    u, y = np.empty(K), np.empty(K)
    for k in range(K):
        y[k] = x[0] + 0.02 * rng.normal()
        e = r[k] - y[k]
        integ += 0.01 * e
        u[k] = 0.5 * e + integ
        acc = -x[0] - 0.6 * x[0] ** 3 - 0.3 * x[1] + u[k]
        x = np.array([x[0] + 0.1 * x[1], x[1] + 0.1 * acc])
    return u, y


def _later_nrmse(model: TaylorIOModel, u: np.ndarray, y: np.ndarray, w: int = 50) -> float:
    sim = model.predict(u, y, init_window=w)
    return float(metrics.nrmse(y[w:, None], sim[w:])[0])


def _auto(u: np.ndarray, y: np.ndarray, **kwargs) -> TaylorIOModel:
    """The automatic fit, as a user's first try (stabilisation notices silenced)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return TaylorIOModel(**kwargs).fit(u, y)


def _against_linear(model: TaylorIOModel, u: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Later data's NRMSE of the fit and of its own linear candidate."""
    return _later_nrmse(model, u, y), _later_nrmse(model.candidates_["linear"], u, y)


@pytest.fixture(scope="module")
def closed_loop():
    return _closed_loop(3000, 1)


def test_short_closed_loop_record_beats_its_linear_model(closed_loop):
    u, y = closed_loop
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TaylorIOModel().fit(u[:1500], y[:1500])
    sel = model.diagnostics_["selection"]
    assert {"linear", "taylor", "linear + 3 tanh branches"} <= set(sel["held_out_mse"])
    assert sel["chosen"] != "linear", sel
    err, err_lin = _against_linear(model, u[1500:], y[1500:])
    assert err < 0.5 * err_lin, (err, err_lin)  # measured: 0.068 against 0.164


def test_an_over_parametrised_fit_is_judged_against_its_linear_model(closed_loop):
    # 5 states, about 430 parameters on 1,200 samples: the data-poor rule adds the
    # ridge-regularised candidates, and the one returned is the lowest held-out error
    # among those that pass the stress test, never above the refined linear model's
    u, y = closed_loop
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TaylorIOModel(n_states=5).fit(u[:1500], y[:1500])
    sel = model.diagnostics_["selection"]
    assert {"linear", "taylor", "taylor, ridge 0.001", "taylor, ridge 0.01"} <= set(
        sel["held_out_mse"]
    )
    kept = set(sel["bounded"]) - set(sel["not_kept"])  # an extra state must halve the error
    errors = {k: v for k, v in sel["held_out_mse"].items() if k in kept}
    assert sel["chosen"] == min(errors, key=errors.get)
    assert errors[sel["chosen"]] <= errors["linear"]
    assert model.candidates_[sel["chosen"]] is model
    ridged = model.diagnostics_["candidates"]["taylor, ridge 0.01"]
    assert ridged["effective_parameters"] < 0.5 * ridged["n_parameters"]  # the penalty binds


def _chain(K: int, seed: int, fs: float = 400.0) -> tuple[np.ndarray, np.ndarray]:
    """Five unit masses in a chain (springs 4000 N/m, light damping), force on the first,
    accelerations of masses 1, 3 and 5 measured at 400 Hz with 1 % noise; the joint
    between masses 2 and 3 has a cubic spring and smooth Coulomb friction. Its five modes
    (2.9 to 19.3 Hz) are sampled 20 to 140 times per period: ten states in all.
    """
    rng = np.random.default_rng(seed)
    n, k, c = 5, 4000.0, 0.4
    lap = 2 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
    lap[-1, -1] = 1
    Km, Cm = k * lap, c * lap
    t = np.arange(K) / fs
    force = sum(
        np.cos(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)) for f in np.arange(1, 80, 0.25)
    )
    force = 30 * force / force.std()

    def acc(q, v, f):
        a = -Km @ q - Cm @ v
        g = 3e6 * (q[2] - q[1]) ** 3 + 0.5 * np.tanh((v[2] - v[1]) / 0.01)
        a[1] += g
        a[2] -= g
        a[0] += f
        return a

    h, q, v = 1 / fs / 4, np.zeros(n), np.zeros(n)
    out = np.empty((K, 3))
    for i in range(K):
        f = force[i]
        out[i] = acc(q, v, f)[[0, 2, 4]]
        for _ in range(4):  # RK4, the force held over the sample
            a1 = acc(q, v, f)
            a2 = acc(q + h / 2 * v, v + h / 2 * a1, f)
            a3 = acc(q + h / 2 * (v + h / 2 * a1), v + h / 2 * a2, f)
            a4 = acc(q + h * (v + h / 2 * a2), v + h * a3, f)
            q = q + h * v + h * h / 6 * (a1 + a2 + a3)
            v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    out += 0.01 * out.std(axis=0) * rng.normal(size=out.shape)
    return force, out


def test_lightly_damped_multi_output_structure_gets_the_states_its_modes_need():
    # the old rule (horizon max(10, 2n), orders up to 6) chose 1 state here, with a
    # held-out error no better than predicting zero; the order search now grows while
    # the largest order is still the best, and the horizon is chosen on held-out data
    force, acc = _chain(9000, 0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        grown = TaylorIOModel(degrees=(1,), max_iter=0).fit(force, acc)
        capped = TaylorIOModel(degrees=(1,), max_iter=0, max_order=6, block_rows=12)
        capped.fit(force, acc)
    assert grown.n_states_ >= 10, grown.diagnostics_["order_selection"]
    best = min(grown.diagnostics_["order_selection"].values())
    best_capped = min(capped.diagnostics_["order_selection"].values())
    assert best < 0.9 * best_capped, (best, best_capped)  # measured 0.63 against 0.79
    assert grown.diagnostics_["block_rows"] > 12
    assert set(grown.diagnostics_["block_rows_selection"]) >= {"12", "24"}


def test_a_mass_with_coulomb_and_stribeck_friction_gets_friction_branches(friction_mass):
    # a polynomial in latent states cannot make a sign: the subspace models alone chose one
    # state here, the refined linear models two, and tanh branches on learned directions
    # (one starts along the output's rate, a velocity) carry the friction
    u, y = friction_mass(4000, 0)
    model = _auto(u[:2500], y[:2500])
    sel = model.diagnostics_["selection"]
    assert model.n_states_ == 2, model.diagnostics_["order_refinement"]
    assert "branches" in sel["chosen"], sel
    err, err_lin = _against_linear(model, u[2500:], y[2500:])
    assert err < 0.6 * err_lin, (err, err_lin)  # measured: 0.083 against 0.31
    assert "tanh(" in model.equations()


def test_a_lagged_form_of_the_friction_mass_gets_friction_on_the_output_difference(
    friction_mass,
):
    # the lagged (NARX) form measures no velocity: its branches start along y[k-1] - y[k-2],
    # by least squares on the measured lags. Sampled at 20 Hz, where friction moves the
    # one-step equation visibly. Its refinement is sensitive (one seed's branches hardly
    # grow), so four records: measured ratios to the linear model 1.04, 0.52, 0.35, 0.78
    ratios = []
    for seed in range(4):
        u, y = friction_mass(6000, seed, dt=0.05)
        model = _auto(u[:3750], y[:3750], structure="lagged", lags=(2, 2))
        sel = model.diagnostics_["selection"]
        assert "branches" in sel["chosen"], sel
        err, err_lin = _against_linear(model, u[3750:], y[3750:])
        ratios.append(err / err_lin)
    assert max(ratios) < 1.1 and np.mean(ratios) < 0.8, ratios  # measured mean: 0.67
    assert "tanh(" in model.equations() and "y~[k-2]" in model.equations()


def _vessel(K: int, seed: int, dt: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """Two cascaded tanks with square-root outflows; the upper one overflows (its level is
    clipped: a hard saturation of one state). Pump flow in, the lower level out, 1 % noise."""
    rng = np.random.default_rng(seed)
    levels = rng.uniform(0.5, 4.5, K // 15 + 1)
    u = np.repeat(levels, rng.integers(15, 45, len(levels)))[:K]
    x1 = x2 = 1.0
    y, h = np.empty(K), dt / 20
    for k in range(K):
        y[k] = x2
        for _ in range(20):
            q1, q2 = 0.06 * np.sqrt(max(x1, 0.0)), 0.05 * np.sqrt(max(x2, 0.0))
            x1 = min(x1 + h * (0.05 * u[k] - q1), 6.0)
            x2 = x2 + h * (q1 - q2)
    return u, y + 0.01 * rng.normal(size=K)


def test_a_saturating_vessel_is_not_left_with_a_diverging_cubic():
    # 1,024 samples, as in the record that showed the problem: the cubic fails the stress
    # test, the linear model is poor (NRMSE 0.48 on later data), and the quadratic tried
    # after the cubic fails comes within 30 % of the lagged form's polynomial NARX with
    # branches (0.107 against 0.085; within 20 % of it, 0.092, until the rounds' last
    # bounded iterates became fallbacks too, which improved the NARX alone)
    u, y = _vessel(3000, 0)
    model = _auto(u[:1024], y[:1024])
    narx = _auto(u[:1024], y[:1024], structure="lagged")
    sel = model.diagnostics_["selection"]
    assert "taylor" not in sel["bounded"]
    assert "taylor, degrees (1, 2)" in sel["held_out_mse"]
    err, err_lin = _against_linear(model, u[1024:], y[1024:])
    err_narx = _later_nrmse(narx, u[1024:], y[1024:])
    assert err < 0.3 * err_lin, (err, err_lin)  # measured: 0.107 against 0.48
    assert err < 0.115, err  # measured 0.1074, the same since the quadratic was tried
    assert err < 1.3 * err_narx, (err, err_narx)  # measured: 0.107 against 0.085


def test_a_bouc_wen_oscillator_gets_its_hysteresis_state(bouc_wen):
    # the hysteresis is a third state, which linear models do not show (2 and 3 states
    # refined are within 10 %): the order is chosen by the Taylor models too, 2 and 3 states
    # a factor of 16 apart after their refinement. With 2 states the best fit reached 0.18
    # against 0.30; with 3 it measures 0.019 against 0.27
    u, y = bouc_wen(6000, 0)
    model = _auto(u[:4000], y[:4000])
    assert model.n_states_ == 3, model.diagnostics_["order_refinement"]
    refined = model.diagnostics_["order_refinement"]
    assert refined["3"]["taylor"] < 0.1 * refined["2"]["taylor"], refined
    assert model.diagnostics_["selection"]["chosen"] != "linear"
    err, err_lin = _against_linear(model, u[4000:], y[4000:])
    assert err < 0.2 * err_lin, (err, err_lin)


def test_a_long_record_starts_from_an_excerpt_and_still_beats_its_linear_model(
    duffing_map, monkeypatch
):
    """A long record (here 8,000 samples with the excerpt cut to 1,500, as 10^7 samples
    are cut to 200,000) starts from its first samples and is fitted on all of them."""
    import taylorid.latent._stages as stages

    monkeypatch.setattr(stages, "START_SAMPLES", 1500)
    rng = np.random.default_rng(11)
    u = rng.uniform(-0.6, 0.6, 10_000)
    y = duffing_map(u) + 0.003 * rng.normal(size=len(u))
    model = _auto(u[:8000], y[:8000], branches=None)
    assert model.diagnostics_["start_samples"] == 1500
    stage = model.diagnostics_["candidates"]["taylor"]["stages"][0]
    assert stage["windows"] * (stage["window"] - stage["burn"]) > 4 * 1500  # all of it fitted
    ours, linear = _against_linear(model, u[8000:], y[8000:])
    assert ours < 0.5 * linear, (ours, linear)


def test_a_long_records_short_stage_reads_a_spread_subset_and_loses_nothing(
    duffing_map, monkeypatch
):
    """The short stage of a long record reads a subset of its windows spread over it (here
    8,000 samples with the short stage cut to 1,500, as Wiener-Hammerstein's 112,000
    window samples are cut to 32,768); the long stage reads every one. The fit must be
    as good on later data as the one whose short stage reads them all."""
    import taylorid.latent._stages as stages

    rng = np.random.default_rng(11)
    u = rng.uniform(-0.6, 0.6, 10_000)
    y = duffing_map(u) + 0.003 * rng.normal(size=len(u))
    fits = {}
    for cap in (10**9, 1500):
        monkeypatch.setattr(stages, "SHORT_STAGE_SAMPLES", cap)
        monkeypatch.setattr(stages, "SHORT_SAMPLES_PER_PARAMETER", 16)
        fits[cap] = _auto(u[:8000], y[:8000], n_states=2, branches=None, hysteresis=False)
    short, long_ = fits[1500].diagnostics_["candidates"]["taylor"]["stages"]
    every = fits[10**9].diagnostics_["candidates"]["taylor"]["stages"]
    assert short["windows"] * short["window"] <= 1500 < every[0]["windows"] * every[0]["window"]
    assert long_["windows"] == every[1]["windows"]  # the long stage reads every window
    ours, linear = _against_linear(fits[1500], u[8000:], y[8000:])
    full, _ = _against_linear(fits[10**9], u[8000:], y[8000:])
    assert ours < 0.5 * linear and ours < 1.25 * full, (ours, full, linear)


def _actuator(u: np.ndarray, noise: float, seed: int) -> np.ndarray:
    """An oscillating hydraulic actuator: a valve lag driving a lightly damped load through
    a saturating (tanh) flow; three states, the load's position measured."""
    rng = np.random.default_rng(seed)
    x, y = np.zeros(3), np.empty(len(u))
    for k in range(len(u)):
        y[k] = x[1]
        v, p, w = x
        x = np.array(
            [0.7 * v + 0.3 * u[k], p + 0.25 * w, w - 0.15 * p - 0.08 * w + 0.25 * np.tanh(2 * v)]
        )
    return y + noise * y.std() * rng.normal(size=len(u))


@pytest.mark.parametrize("seed", [11, 31])
def test_a_short_record_of_a_three_state_actuator_gets_three_states_and_beats_its_arx(seed):
    """500 samples (held steps of 5): the order search's linear models choose 2 states; the
    whole fits up the orders find the third. Over seeds 1, 11, 21, 31, 41 the later data's
    NRMSE went from 0.234, 0.328, 0.305, 0.253, 0.295 (2 states) to 0.329, 0.007, 0.119,
    0.109, 0.205: better on four of five, and better than its linear model on four."""
    u = np.repeat(np.random.default_rng(seed).normal(size=100), 5)
    model = TaylorIOModel().fit(u, _actuator(u, 0.02, seed + 1))
    d = model.diagnostics_
    assert model.n_states_ >= 3
    assert min(float(d["order_ascent"][k]) for k in d["order_ascent"] if k != "2") < 0.1 * float(
        d["order_ascent"]["2"]
    )
    floor = d["floor"]
    assert floor["beaten"] and floor["model"] < 0.1 * floor["arx"]["held_out_mse"]
    assert floor["model"] < 0.01 * floor["mean"]
    later = np.repeat(np.random.default_rng(5).normal(size=200), 5)
    err, err_lin = _against_linear(model, later, _actuator(later, 0.0, 6))
    assert err < 0.5 * err_lin, (err, err_lin)  # measured 0.007 / 0.344 and 0.109 / 0.272


def _hardening(n: int, seed: int, dt: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """A hardening oscillator: two states, a cubic spring three times the linear one at the
    largest swings, damping 0.1 of critical (semi-implicit Euler, ``dt``), driven by a
    low-passed random force; its position read in steps of 0.01."""
    rng = np.random.default_rng(seed)
    u = 2.0 * np.convolve(rng.normal(size=n + 19), np.ones(20) / np.sqrt(20), "valid")
    x = v = 0.0
    y = np.empty(n)
    for k in range(n):
        y[k] = x
        v += dt * (-4.0 * x - 0.4 * v - 3.0 * x**3 + u[k])
        x += dt * v
    return u, np.round(y / 0.01) * 0.01


@pytest.mark.parametrize("seed", [3, 4])
def test_a_strongly_nonlinear_short_record_gets_its_own_order_from_below(seed):
    """1,700 samples: the subspace search's linear models take 3 and 4 states (seeds 3, 4)
    to imitate the cubic spring, and the whole fits there simulated later data at NRMSE
    0.022 and 0.278. The scan of the orders below keeps 2 states: 0.0052 and 0.0053 (on
    another record of the class the search took 6 states: 0.35, then 0.011)."""
    u, y = _hardening(1700, seed)
    model = _auto(u, y)
    scan = model.diagnostics_["order_descent"]
    assert scan["chosen"] == 2 and model.n_states_ <= 3  # and perhaps a hysteresis state
    assert max(int(k) for k in scan if k != "chosen") >= 3  # the search's own choice
    later_u, later_y = _hardening(1500, 50 + seed)
    err, err_lin = _against_linear(model, later_u, later_y)
    assert err < 0.01 and err < 0.05 * err_lin, (err, err_lin)


def test_a_model_that_cannot_beat_an_arx_is_not_returned_silently():
    """One linear state for the three-state actuator, refinement off: an ARX of the
    held-out search's orders simulates the held-out blocks better, and the fit says so."""
    u = np.repeat(np.random.default_rng(1).normal(size=100), 5)
    y = _actuator(u, 0.02, 2)
    weak = TaylorIOModel(n_states=1, degrees=(1,), branches=(), hysteresis=False, max_iter=0)
    with pytest.warns(UserWarning, match=r"does not beat a least-squares ARX \(lags \d, \d\)"):
        weak.fit(u, y)
    floor = weak.diagnostics_["floor"]
    assert not floor["beaten"] and floor["arx"]["held_out_mse"] < floor["model"]


def test_the_race_stops_only_candidates_that_cannot_win(monkeypatch):
    """The saturating vessel's cubic escapes (its held-out free run after the short stage is
    hundreds of times the linear model's): it stops there, and the model returned is, to
    the bit, the one a fit without the race returns."""
    from taylorid.latent import _stages

    u, y = _vessel(3000, 0)
    raced = _auto(u[:1024], y[:1024])
    race = raced.diagnostics_["selection"]["race"]
    assert race["taylor"]["stages"] == 1 and "after stage 1" in race["taylor"]["stopped"]
    assert race[raced.diagnostics_["selection"]["chosen"]]["stopped"] is None
    assert all(v["seconds"] >= 0 for v in race.values())
    monkeypatch.setattr(_stages, "RACE_REACH", np.inf)
    full = _auto(u[:1024], y[:1024])
    assert full.diagnostics_["selection"]["race"]["taylor"]["stages"] == 2
    assert raced.diagnostics_["selection"]["chosen"] == full.diagnostics_["selection"]["chosen"]
    np.testing.assert_array_equal(raced.theta_, full.theta_)


def _hydraulic(u: np.ndarray, seed: int, noise: float = 0.03) -> np.ndarray:
    """An oscillating hydraulic actuator with a dead zone in its valve: a valve lag, the
    dead zone, a lightly damped load whose position is measured."""
    rng = np.random.default_rng(seed)
    x, y = np.zeros(3), np.empty(len(u))
    for k in range(len(u)):
        y[k] = x[1]
        dz = np.sign(x[0]) * max(abs(x[0]) - 0.2, 0.0)
        x = np.array([0.6 * x[0] + 0.4 * u[k], x[1] + 0.3 * x[2],
                      x[2] - 0.2 * x[1] - 0.05 * x[2] + 0.3 * dz])  # fmt: skip
    return y + noise * y.std() * rng.normal(size=len(u))


@pytest.mark.parametrize("seed", [1, 6])
def test_a_short_record_the_state_form_cannot_fit_gets_the_lagged_form(seed, tmp_path):
    """250 samples of the hydraulic actuator (held steps of 4): the state form does not
    beat its ARX on the held-out blocks, so the lagged form is fitted too and returned.
    On later data it beats both the state form's model and its linear model: measured
    NRMSE 0.261 against a state form that diverges (seed 1), 0.694 against 0.922 (seed 6),
    and 0.99 and 0.96 for the linear models. Over seeds 1 to 6 the lagged form was
    returned on four; on the other two it was as good as the state form (0.54) on later
    data."""

    def steps(n: int, s: int) -> np.ndarray:
        return np.repeat(np.random.default_rng(s).normal(size=n // 4 + 1), 4)[:n]

    u = steps(250, seed)
    y = _hydraulic(u, seed + 1)
    model = _auto(u, y)
    d = model.diagnostics_
    sel = d["selection"]
    assert sel["forms"]["state"] > d["floor"]["arx"]["held_out_mse"]  # the state form lost
    assert sel["form"].startswith("lagged") and sel["chosen"].startswith(sel["form"])
    assert d["floor"]["model"] < sel["forms"]["state"]
    later_u = steps(1000, 50 + seed)
    later_y = _hydraulic(later_u, 60 + seed, 0.0)
    state = _auto(u, y, structure="state")
    ours = _later_nrmse(model, later_u, later_y)
    theirs = _later_nrmse(state, later_u, later_y)
    assert ours < 0.8 * (theirs if np.isfinite(theirs) else np.inf), (ours, theirs)
    assert ours < 0.8 * _later_nrmse(model.candidates_["linear"], later_u, later_y)
    model.save(tmp_path / "m.json")  # the form chosen reads back and runs the same
    back = ti_load(tmp_path / "m.json")
    assert back.diagnostics_["selection"]["form"] == sel["form"]
    np.testing.assert_array_equal(back.predict(later_u, later_y, init_window=50),
                                  model.predict(later_u, later_y, init_window=50))  # fmt: skip


def _axis(r: np.ndarray, seed: int, dt: float = 0.01, noise: float = 0.002) -> np.ndarray:
    """A positioning axis (an integrator, no spring) under a PD loop, with Coulomb, viscous
    and Stribeck friction (`_friction_mass_record`'s): the reference in, the position out."""
    rng = np.random.default_rng(seed)
    fc, fs, vs, c, kp, kd = 0.4, 0.6, 0.1, 0.3, 4.0, 1.0
    x = v = 0.0
    y, h = np.empty(len(r)), dt / 10
    for i in range(len(r)):
        y[i] = x
        for _ in range(10):
            friction = (fc + (fs - fc) * np.exp(-((v / vs) ** 2))) * np.tanh(v / 0.002) + c * v
            v += h * (kp * (r[i] - x) - kd * v - friction)
            x += h * v
    return y + noise * rng.normal(size=len(r))


def _moves(n: int, seed: int) -> np.ndarray:
    """A reference that moves from where it is, held 40 to 160 samples."""
    rng = np.random.default_rng(seed)
    levels = np.cumsum(rng.uniform(-1, 1, n // 20 + 1))
    return np.repeat(levels, rng.integers(40, 160, len(levels)))[:n]


@pytest.mark.parametrize(
    "seed",
    [
        1,
        2,
        pytest.param(
            3,
            marks=pytest.mark.xfail(
                strict=True,
                reason="the order search takes 11 states and a hysteresis state: 0.066 on "
                "later data against its linear model's 0.020",
            ),
        ),
    ],
)
def test_a_positioning_axis_with_stribeck_friction_beats_its_linear_model_on_later_data(seed):
    """4,000 samples of the axis under its PD loop; later data another reference's 4,000
    samples. Measured NRMSE: 0.0127 against its linear model's 0.0382 (seed 1), 0.0015
    against 0.0908 (seed 2), both with two states and tanh branches; seed 3 fails."""
    r = _moves(4000, seed)
    model = _auto(r, _axis(r, seed + 1))
    later = _moves(4000, 50 + seed)
    err, err_lin = _against_linear(model, later, _axis(later, 60 + seed, noise=0.0))
    assert err < 0.5 * err_lin, (err, err_lin)


def test_an_overflowing_tank_with_a_quantised_level_gets_its_clip_from_softplus_branches():
    # the upper tank overflows (a hard clip of its level), and the lower level is read in
    # steps of 0.02 (twice its noise's deviation). A softplus branch with an offset is the
    # clip's hinge. Measured on later data (NRMSE), seeds 0, 1 and 2: the linear model
    # with softplus branches 0.040, 0.023 and 0.014 (2 states each; 1 state and a
    # hysteresis state for seed 1), the automatic fit (tanh branches) 0.084, 0.022 and
    # 0.085, the linear models 0.25 to 0.39. Seed 2's fits took 10 states before the
    # order scan below the subspace choice (0.12 and 0.21)
    errors = {"auto": [], "clip": []}
    for seed in (0, 1, 2):
        u, y = _vessel(3000, seed)
        y = np.round(y / 0.02) * 0.02
        auto = _auto(u[:1500], y[:1500])
        clip = _auto(u[:1500], y[:1500], branches=("softplus",) * 3)
        assert any("softplus" in k for k in clip.diagnostics_["selection"]["held_out_mse"])
        err_auto, err_lin = _against_linear(auto, u[1500:], y[1500:])
        err_clip, clip_lin = _against_linear(clip, u[1500:], y[1500:])
        assert max(auto.n_states_, clip.n_states_) <= 3, seed  # the tanks' two, or one more
        assert err_auto < 0.35 * err_lin, (seed, err_auto, err_lin)
        assert err_clip < 0.25 * clip_lin, (seed, err_clip, clip_lin)
        errors["auto"].append(err_auto)
        errors["clip"].append(err_clip)
    assert np.median(errors["clip"]) < 0.9 * np.median(errors["auto"]), errors


@pytest.mark.parametrize("seed", [3, 5])
def test_a_direction_blind_speed_sensor_gets_a_nonlinear_output_map(seed, blind_drive, tmp_path):
    """500 samples (held steps of 5) of a zero-mean input: the output is even in the states,
    so the linear model and the ARX explain little more than the mean, and the linear output
    map's fit is no better than the mean on later data. The Taylor map's whole fit, its
    linear part from the internal signal, wins on the held-out blocks. Later data's NRMSE
    over seeds 1 to 6: 1.01, 1.02, 1.01, 0.97, 0.91, 1.09 with one state before; 0.60,
    0.44, 0.44, 0.09, 0.49, 0.53 now (on 300 and 400 samples, two and four seeds: 0.55 to
    0.89, from 0.93 to 1.35 before; on seeds 5 and 6 the Taylor map started from the
    linear model of u to y did not win: 0.76 and 1.05 on the held-out blocks against the
    linear map's 0.76 and 0.96)."""

    def steps(n: int, s: int) -> np.ndarray:
        return np.repeat(np.random.default_rng(s).normal(size=n // 5 + 1), 5)[:n]

    u = steps(500, seed)
    model = _auto(u, blind_drive(u, seed + 1))
    d = model.diagnostics_
    assert d["output_map"]["chosen"] == "internal signal", d["output_map"]
    errors = d["output_map"]["held_out_mse"]
    assert errors["internal signal"] < 0.5 * errors["linear"], errors
    whole = d["output_map"]["record_mse"]
    assert whole["internal signal"] < whole["linear"], whole
    assert d["floor"]["beaten"] and d["floor"]["model"] < 0.2 * d["floor"]["mean"]
    assert model.form_.lib_g.degrees_ != (1,)
    assert max(model.form_.lib_f.degrees_) == 1  # a linear plant read through a polynomial
    assert model.degrees_ == (1, 2, 3)  # the degrees of f and g together
    assert any(k.startswith("linear output: ") for k in d["selection"]["held_out_mse"])
    later_u = steps(1000, 50 + seed)
    later_y = blind_drive(later_u, 60 + seed, 0.0)
    err, err_lin = _against_linear(model, later_u, later_y)
    assert err < 0.6 and err < 0.6 * err_lin, (err, err_lin)  # measured 0.44 / 1.02, 0.49 / 1.02
    model.save(tmp_path / "m.json")  # the map chosen reads back and runs the same
    back = ti_load(tmp_path / "m.json")
    np.testing.assert_array_equal(back.predict(later_u, later_y, init_window=50),
                                  model.predict(later_u, later_y, init_window=50))  # fmt: skip


def test_a_linear_output_map_that_explains_the_output_is_kept_without_a_second_fit(blind_drive):
    """The same drive read by a sensor that keeps the sign: its linear model explains most of
    the output, so no fit with Taylor terms in the output map is made."""
    u = np.repeat(np.random.default_rng(1).normal(size=100), 5)
    model = _auto(u, blind_drive(u, 2, blind=False))
    d = model.diagnostics_
    assert "output_map" not in d
    assert d["floor"]["arx"]["held_out_mse"] < 0.5 * d["floor"]["mean"]
