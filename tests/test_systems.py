import math
import warnings

import numpy as np
import pytest

from taylorid import ExactSolver, IllConditionedWarning, TaylorModel, metrics, sampling, signals
from taylorid.studies.systems import FlexibleJointRobot, RobotParameters, paper_test


@pytest.fixture(scope="module")
def robot():
    return FlexibleJointRobot()


@pytest.fixture(scope="module")
def runs(robot):
    out = {}
    for k in (2, 3):
        e = paper_test(k, duration=6.0)
        out[k] = robot.simulate(e.t, e.u)
    return out


def test_linearisation_eigenvalues_match_degree_one_block(robot):
    # numerical Jacobian of rhs at the origin, independent of taylor_coefficients
    h = 1e-7
    A = np.zeros((5, 5))
    for j in range(5):
        dx = np.zeros((1, 5))
        dx[0, j] = h
        A[:, j] = (robot.rhs(dx, [[0.0]]) - robot.rhs(-dx, [[0.0]]))[0] / (2 * h)
    coef = robot.taylor_coefficients((1, 3))
    A_taylor = coef[:, :5]  # degree-1 block, state columns
    ev = np.sort_complex(np.linalg.eigvals(A))
    ev_taylor = np.sort_complex(np.linalg.eigvals(A_taylor))
    np.testing.assert_allclose(ev, ev_taylor, rtol=1e-6)
    assert np.all(ev.real < 0)  # hanging link: stable equilibrium
    p = robot.params
    np.testing.assert_allclose(coef[4, 5], 1 / p.La)  # Ia' = (Vm - Kb w2 - R Ia) / La


def test_current_equation_has_the_physical_sign(robot):
    p = robot.params
    x = np.array([[0, 0, 0, 2.0, 0.5]])
    got = robot.rhs(x, [[3.0]])[0, 4]
    assert got == pytest.approx((3.0 - p.Kb * 2.0 - p.R * 0.5) / p.La)


def test_simulate_integrates_rhs(robot):
    h = 1e-5  # well below the electrical time constant La/R = 69 us
    t = np.arange(0, 0.5, h)
    u = signals.multisine(t, 2.0, 20.0, 8, amplitude=1.0)
    d = robot.simulate(t, u)
    # fourth-order differences of the trajectory against rhs at the samples
    fd = (-d.x[4:] + 8 * d.x[3:-1] - 8 * d.x[1:-3] + d.x[:-4]) / (12 * h)
    ref = d.x_dot[2:-2]
    err = np.max(np.abs(fd - ref), axis=0) / np.max(np.abs(ref), axis=0)
    assert np.all(err < 1e-3), err


def test_taylor_coefficients_follow_the_sine_series(robot):
    p = robot.params
    coef = robot.taylor_coefficients((1, 3, 5))
    from taylorid import MonomialLibrary

    names = (
        MonomialLibrary((1, 3, 5))
        .fit(np.zeros((1, 6)))
        .get_feature_names(["t1", "w1", "t2", "w2", "ia", "vm"])
    )
    mgl_i = p.m * p.g * p.l / p.I
    assert coef[1, names.index("t1^3")] == pytest.approx(mgl_i / 6)
    assert coef[1, names.index("t1^5")] == pytest.approx(-mgl_i / math.factorial(5))
    assert coef[1, names.index("t1")] == pytest.approx(-(p.K + p.m * p.g * p.l) / p.I)


def test_parameters_are_frozen_and_overridable():
    r = FlexibleJointRobot(K=2.0)
    assert r.params.K == 2.0 and RobotParameters().K == 1.61
    with pytest.raises(AttributeError):
        r.params.K = 3.0  # type: ignore[misc]
    phys = FlexibleJointRobot(back_emf_in_damping=False).params
    assert phys.KMB == phys.B


def test_noise_is_seeded_and_relative(robot):
    e = paper_test(3, duration=1.0)
    a = robot.simulate(e.t, e.u, noise=0.01, seed=4)
    b = robot.simulate(e.t, e.u, noise=0.01, seed=4)
    np.testing.assert_array_equal(a.x_noisy, b.x_noisy)
    rel = np.std(a.x_noisy - a.x, axis=0) / np.std(a.x, axis=0)
    np.testing.assert_allclose(rel, 0.01, rtol=0.1)


def test_least_squares_recovers_taylor_coefficients(robot, runs):
    d = runs[3]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IllConditionedWarning)
        model = TaylorModel(degrees=(1, 3)).fit(d.x, d.u, x_dot=d.x_dot)
    truth = robot.taylor_coefficients((1, 3))
    lin = slice(0, 6)
    rel = np.max(np.abs(model.coef_[:, lin] - truth[:, lin]), axis=1) / np.max(
        np.abs(truth[:, lin]), axis=1
    )
    assert np.all(rel < 1e-3), rel
    j = model.feature_names_.index("x1^3")
    assert model.coef_[1, j] == pytest.approx(truth[1, j], rel=0.05)


def test_d_optimal_beats_successive_and_random(robot, runs):
    d, val = runs[3], runs[2]
    from taylorid import MonomialLibrary

    # 1 % measurement noise on states and derivatives: the regime where A's
    # conditioning decides how much of the noise reaches the coefficients
    rng = np.random.default_rng(0)
    x = d.x + 0.01 * d.x.std(axis=0) * rng.standard_normal(d.x.shape)
    xd = d.x_dot + 0.01 * d.x_dot.std(axis=0) * rng.standard_normal(d.x.shape)
    theta = MonomialLibrary((1, 3)).fit_transform(np.hstack([x, d.u]))
    N = theta.shape[0]

    def fit_err(idx):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IllConditionedWarning)
            m = TaylorModel(solver=ExactSolver(selection=idx, allow_singular=True)).fit(
                x, d.u, x_dot=xd
            )
        return float(np.mean(metrics.nrmse(val.x_dot, m.predict(val.x, val.u))))

    opt = sampling.d_optimal(theta)
    others = [
        sampling.contiguous(N, 62, start=s, spacing=sp) for s in (0, 9, 99) for sp in (1, 5, 50)
    ]
    others += [sampling.random(N, 62, seed=k) for k in range(10)]
    det_opt = sampling.log10_abs_det(theta, opt, scaled=False)
    err_opt = fit_err(opt)
    for idx in others:
        assert det_opt > sampling.log10_abs_det(theta, idx, scaled=False)
        assert err_opt < fit_err(idx)


def test_paper_tests_are_amplitude_limited_and_distinct():
    us = [paper_test(k, duration=2.0).u for k in (1, 2, 3)]
    for u in us:
        assert np.max(np.abs(u)) <= 1.0 + 1e-12
    assert set(np.unique(us[0])) == {-1.0, 1.0}  # a two-level square wave
    with pytest.raises(ValueError, match="tests 1, 2 and 3"):
        paper_test(4)
