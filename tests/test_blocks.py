"""The Wiener-Hammerstein start (`taylorid.latent._blocks`): a static nonlinearity between
two filters, read off the linear model by splitting its poles and zeros."""

import warnings
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.signal as sig

from taylorid import TaylorIOModel, metrics
from taylorid.latent import _blocks
from taylorid.latent._taylor import state_space_bases
from taylorid.latent.subspace import n4sid
from taylorid.structures import StateSpaceStructure

G1 = ([0.0, 0.4, 0.2], [1.0, -1.1, 0.5])  # a resonant pair
G2 = ([0.0, 0.3], [1.0, -0.7])  # a smooth low-pass, strictly proper


def _cascade(K: int, f, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``y = G2(f(G1 u))`` for Gaussian ``u``, scaled to unit deviation."""
    u = np.random.default_rng(seed).standard_normal(K)
    y = sig.lfilter(*G2, f(sig.lfilter(*G1, u)))
    return u, (y - y.mean()) / y.std()


def _linear_form(lin, degrees=(2, 3), bias=True, m=1):
    n = lin.n_states
    lib_f, lib_g = state_space_bases(n, m, degrees, bias, (), True, False)
    F = np.zeros((n, lib_f.n_output_features_))
    G = np.zeros((lin.C.shape[0], lib_g.n_output_features_))
    F[:, lib_f.linear_columns_] = np.hstack([lin.A, lin.B])
    G[:, lib_g.linear_columns_] = np.hstack([lin.C, lin.D])
    form = StateSpaceStructure(n, m, lin.C.shape[0], lib_f, lib_g, F, G, F == F, G == G)
    return form, form.pack(F, G)


def _free_run(form, theta, u):
    F, G = form.unpack(theta)
    x, out = np.zeros(form.n), np.empty(len(u))
    for k in range(len(u)):
        z = np.r_[x, u[k]][None]
        out[k] = (G @ form.lib_g.transform(z)[0])[0]
        x = F @ form.lib_f.transform(z)[0]
    return out


def test_a_cascade_with_a_cubic_between_its_filters_starts_near_exact():
    # the static polynomial lies in the basis: the split that matches the filters explains
    # all that the linear model leaves (measured: 99.9 %; the free run's MSE 1e-4 of the
    # linear model's, the rest is the subspace model's error in the poles)
    u, y = _cascade(6000, lambda v: v + 0.3 * v**2 - 0.25 * v**3)
    lin = n4sid(u[:, None], y[:, None], 3, horizon=12)
    form, theta = _linear_form(lin)
    start, info = _blocks.wiener_hammerstein_start(
        form, theta, lin, [SimpleNamespace(u=u[:, None], y=y[:, None])], (2, 3)
    )
    assert (info["poles_first"], info["poles_second"]) == (2, 1)
    assert info["explained"] > 0.995, info
    e_start = np.mean((_free_run(form, start, u) - y) ** 2)
    e_lin = np.mean((_free_run(form, theta, u) - y) ** 2)
    assert e_start < 1e-2 * e_lin, (e_start, e_lin)


def test_the_nonlinearity_in_the_basis_is_the_polynomial_of_the_internal_signal():
    form, _ = _linear_form(n4sid(*[a[:, None] for a in _cascade(2000, np.tanh)], 2, horizon=8))
    rng = np.random.default_rng(1)
    wd, b = rng.standard_normal(3), rng.standard_normal(2)
    coef = {0: 0.1, 2: -0.4, 3: 0.7}
    F = _blocks._polynomial_columns(form, wd, b, coef)
    z = rng.uniform(-3, 3, (50, 3))
    v = z @ wd
    want = np.outer(0.1 + -0.4 * v**2 + 0.7 * v**3, b)
    np.testing.assert_allclose(form.lib_f.transform(z) @ F.T, want, atol=1e-9)


@pytest.mark.parametrize(
    "why", ["two inputs", "only the linear degree", "continuous time"], ids=lambda w: w
)
def test_the_start_applies_only_to_one_input_one_output_discrete_polynomials(why):
    u, y = _cascade(2000, np.tanh)
    lin = n4sid(u[:, None], y[:, None], 2, horizon=8)
    degrees = (2, 3)
    if why == "two inputs":
        U = np.c_[u, np.roll(u, 3)]
        lin = n4sid(U, y[:, None], 2, horizon=8)
        form, theta = _linear_form(lin, m=2)
        rec = SimpleNamespace(u=U, y=y[:, None])
    else:
        form, theta = _linear_form(lin)
        rec = SimpleNamespace(u=u[:, None], y=y[:, None])
    if why == "only the linear degree":
        degrees = ()
    if why == "continuous time":
        form.continuous = True
    assert _blocks.wiener_hammerstein_start(form, theta, lin, [rec], degrees) is None


def test_spurious_far_zeros_go_to_neither_filter():
    # a strictly proper plant's subspace model has a small direct term, hence large zeros
    # that neither filter has; the split may drop them (zeros outside the unit circle)
    poles = [np.array([0.5 + 0.3j, 0.5 - 0.3j]), np.array([0.7])]
    zeros = [np.array([4.0j, -4.0j]), np.array([0.2])]
    splits = list(_blocks._splits(poles, zeros))
    # the second filter holds the pair, the real pole or both (it needs a pole); the far
    # pair goes to either filter or to neither, the zero 0.2 to either; each filter
    # proper: 3, 3 and 2 splits, of which 2, 2 and 1 drop the far pair
    assert len(splits) == 8
    degree = lambda num: len(np.trim_zeros(num, "f")) - 1  # noqa: E731
    zeros_kept = [degree(n1) + degree(n2) for (n1, _), (n2, _) in splits]
    assert sorted(zeros_kept) == [1, 1, 1, 1, 1, 3, 3, 3]


def _diode_cascade(K: int, seed: int, noise: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """A Wiener-Hammerstein circuit: a third-order Chebyshev low-pass, a one-sided soft clip
    (a diode's), a third-order inverse Chebyshev with a delay; 1 % output noise."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(K)
    b2, a2 = sig.cheby2(3, 30, 0.3)
    v = sig.lfilter(*sig.cheby1(3, 0.5, 0.2), u)
    y = sig.lfilter(np.r_[0.0, b2[:-1]], a2, np.where(v > 0, 0.3 * np.tanh(v / 0.3), v))
    return u, y + noise * y.std() * rng.standard_normal(K)


def test_a_wiener_hammerstein_circuit_gets_a_cascade_start_and_beats_its_linear_model():
    # measured (seed 2, 8,000 samples): the split puts 2 poles before the clip and 2 after
    # (the order search keeps 4 of the 6 states); its start's held-out error is 0.019
    # against the linear start's 0.080; the smoothed states' least squares starts better
    # still (0.0099) and is chosen; later data's NRMSE 0.016 against the linear model's 0.30
    u, y = _diode_cascade(10_000, 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TaylorIOModel().fit(u[:8000], y[:8000])
    init = model.diagnostics_["initialisation"]
    scores = init["held_out_mse"]
    assert scores[_blocks.CASCADE] < 0.4 * scores["linear"], scores
    assert init["wiener_hammerstein"]["explained"] > 0.6, init
    later = [
        float(metrics.nrmse(y[8050:, None], m.predict(u[8000:], y[8000:], init_window=50)[50:])[0])
        for m in (model, model.candidates_["linear"])
    ]
    assert later[0] < 0.2 * later[1], later


@pytest.mark.parametrize("seed", [1, 2])
def test_a_cascade_with_a_smooth_nonlinearity_starts_from_its_split_and_reaches_the_noise(seed):
    # the class the start is for: a static polynomial between a resonant pair and a first-
    # order lag, 4,000 samples, 2 % output noise. Measured (seeds 1, 2, 3): the order search
    # finds the 3 states; the split (2 poles, then 1) starts at held-out 0.00050, against
    # 0.0016 for the smoothed states' least squares and 0.047 for the linear model; its
    # internal signal is the fourth branch direction; later data's NRMSE 0.020 (the noise's
    # own) against 0.16 to 0.20 for the linear model
    rng = np.random.default_rng(seed)
    u = 0.4 * rng.standard_normal(6000)
    v = sig.lfilter(*G1, u)
    y = sig.lfilter(*G2, v + 0.3 * v**2 - 0.25 * v**3)
    y = y + 0.02 * y.std() * rng.standard_normal(len(y))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TaylorIOModel().fit(u[:4000], y[:4000])
    init = model.diagnostics_["initialisation"]
    assert init["chosen"] == _blocks.CASCADE, init["held_out_mse"]
    split = init["wiener_hammerstein"]
    assert (split["poles_first"], split["poles_second"]) == (2, 1), split
    assert "linear + 4 tanh branches" in model.diagnostics_["selection"]["held_out_mse"]
    later = [
        float(metrics.nrmse(y[4050:, None], m.predict(u[4000:], y[4000:], init_window=50)[50:])[0])
        for m in (model, model.candidates_["linear"])
    ]
    assert later[0] < 0.023, later  # the noise is 0.020 of the output's deviation
    assert later[0] < 0.15 * later[1], later


def test_the_internal_signal_of_an_output_even_in_the_states_is_found(blind_drive):
    """A direction-blind sensor: the quadratic form on Laguerre filters of the input finds the
    pulley's speed (measured correlation 0.90 to 0.92 over seeds 1 to 6), which no linear
    term of the same filters explains."""
    from taylorid.latent._internal import internal_signal, signal_order
    from taylorid.latent._stages import split_records
    from taylorid.simulation._record import Record

    u = np.repeat(np.random.default_rng(1).normal(size=100), 5)
    y = blind_drive(u, 2)
    rec = Record(u=((u - u.mean()) / u.std())[:, None], y=((y - y.mean()) / y.std())[:, None],
                 span=slice(0, 500), source=0)  # fmt: skip
    est, _ = split_records([rec], 0.2)
    v, info = internal_signal([rec], est)
    speed = blind_drive(u, 2, internal=True)
    assert abs(np.corrcoef(v[0][50:], speed[50:])[0, 1]) > 0.85
    assert info["explained"] > info["linear_explained"] + 0.5  # measured 0.71 and 0.13
    assert np.std(v[0][est[0].span]) == pytest.approx(1.0, abs=0.05)
    two = Record(u=rec.u, y=np.hstack([rec.y, rec.y]), span=rec.span, source=0)
    assert internal_signal([two], split_records([two], 0.2)[0]) is None  # one output only
    assert signal_order({1: 0.7, 2: 0.009, 3: 0.006}) == 2
    assert signal_order({1: 0.7, 2: 0.3}) == 2  # none explains 99 %: the best
