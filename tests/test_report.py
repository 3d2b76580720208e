"""The input-output report and what it is built from: verdicts, figures that read at 10^5
samples, frequency responses, poles and zeros, `compare`, standard errors and `summary`."""

import json
import warnings

import numpy as np
import pytest
import scipy.signal as sig

import taylorid as ti
from taylorid.dynamics import Linearization
from taylorid.exceptions import DataError
from taylorid.reporting._figures import (
    ENVELOPE_BINS,
    empirical_response,
    envelope,
    frequency_response,
    record_figure,
    transmission_zeros,
)
from taylorid.reporting._verdict import diagnostic_rows, verdicts


def _first_order(u: np.ndarray, a: float = 0.7, b: float = 0.5) -> np.ndarray:
    """y[k] = x[k], x[k+1] = a x[k] + b u[k]."""
    x = np.zeros(len(u) + 1)
    for k in range(len(u)):
        x[k + 1] = a * x[k] + b * u[k]
    return x[: len(u)]


def _wiener(u: np.ndarray) -> np.ndarray:
    """A linear filter then a cubic: the class where the Taylor model beats its linear one."""
    v = sig.lfilter([0.0, 0.4], [1.0, -0.6], u)
    return v + 0.5 * v**3


@pytest.fixture(scope="module")
def wiener_fit():
    rng = np.random.default_rng(5)
    u = rng.standard_normal(3000)
    y = _wiener(u) + 0.01 * rng.standard_normal(3000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = ti.TaylorIOModel(n_states=1, degrees=(1, 2, 3), max_iter=30).fit(u[:2000], y[:2000])
    return model, u, y


# ----------------------------------------------------------------------- figures
def test_the_envelope_keeps_every_extreme_of_a_long_record():
    rng = np.random.default_rng(0)
    a = rng.standard_normal(100_000)
    a[12_345] = 9.0  # one spike: a decimated line would lose it
    c, lo, hi = envelope(np.arange(len(a), dtype=float), a)
    assert len(c) == ENVELOPE_BINS
    assert hi.max() == 9.0 and lo.min() == a.min()
    assert np.all(lo <= hi)


def test_a_long_record_is_drawn_as_a_band_not_a_solid_line():
    pytest.importorskip("matplotlib")
    k = np.arange(100_000, dtype=float)
    y = np.sin(k / 300.0)[:, None]
    fig = record_figure(k, y, [("model", 0.9 * y)], ["y"], 10, "sample")
    whole, zoom, _ = fig.axes[:3]
    assert all(len(line.get_xdata()) <= 4 * ENVELOPE_BINS for line in whole.lines)
    assert whole.collections  # the min-max bands
    assert max(len(line.get_xdata()) for line in zoom.lines) == 600  # the zoomed window


def test_frequency_response_is_the_transfer_function_on_the_unit_circle():
    lin = Linearization(
        np.array([[0.7]]),
        np.array([[0.5]]),
        np.array([[1.0]]),
        np.zeros((1, 1)),
        np.zeros(1),
        np.zeros(1),
        dt=1.0,
        time="discrete",
    )
    f = np.array([0.0, 0.1, 0.25, 0.5])
    H = frequency_response(lin, f, 1.0)[:, 0, 0]
    z = np.exp(2j * np.pi * f)
    np.testing.assert_allclose(H, 0.5 / (z - 0.7), rtol=1e-12)
    cont = Linearization(
        np.array([[-2.0]]),
        np.array([[2.0]]),
        np.array([[1.0]]),
        np.zeros((1, 1)),
        np.zeros(1),
        np.zeros(1),
        dt=None,
    )
    np.testing.assert_allclose(frequency_response(cont, np.array([0.0]), 0.1)[0, 0, 0], 1.0)


def test_the_data_estimate_finds_a_known_filter_where_coherent():
    rng = np.random.default_rng(1)
    u = rng.standard_normal((40_000, 1))
    y = _first_order(u[:, 0])[:, None] + 0.05 * rng.standard_normal((40_000, 1))
    f, H, coh = empirical_response(u, y, 1.0)
    z = np.exp(2j * np.pi * f)
    truth = 0.5 / (z - 0.7)
    ok = coh[:, 0, 0] > 0.9
    assert ok.mean() > 0.8
    err = np.abs(H[ok, 0, 0] - truth[ok]) / np.abs(truth[ok])
    assert np.median(err) < 0.05


def test_transmission_zeros_of_a_known_system():
    # H(z) = (z - 0.5) / ((z - 0.9)(z - 0.2)) in controllable form
    A = np.array([[1.1, -0.18], [1.0, 0.0]])
    B = np.array([[1.0], [0.0]])
    C = np.array([[1.0, -0.5]])
    lin = Linearization(A, B, C, np.zeros((1, 1)), np.zeros(2), np.zeros(1), dt=1.0)
    np.testing.assert_allclose(transmission_zeros(lin), [0.5], atol=1e-10)
    np.testing.assert_allclose(np.sort(lin.poles().real), [0.2, 0.9], atol=1e-12)
    wide = Linearization(A, np.hstack([B, B]), C, np.zeros((1, 2)), np.zeros(2), np.zeros(2), 1.0)
    assert transmission_zeros(wide).size == 0  # not square: no transmission zeros said


# ----------------------------------------------------------------------- verdicts
def _rows(nrmse):
    return [{"free_run_nrmse": v, "free_run_fit_percent": 100 * (1 - v)} for v in nrmse]


def test_verdicts_say_which_test_fails_and_why():
    said = verdicts(
        ["y"],
        ["u"],
        _rows([0.3]),
        [0.2],
        np.array([0.96]),
        np.array([[0.4]]),
        25,
        floor={"beaten": False, "model": 1.0, "mean": 0.9, "arx": {"held_out_mse": 0.5}},
    )
    text = " ".join(s for _, s in said)
    levels = dict((s.split(":")[0], lv) for lv, s in said)
    assert "does not beat its own linear model on y (NRMSE 0.3 against 0.2)" in text
    assert "96 % of lags 1 to 25 fall outside" in text and "not white" in text
    assert "correlated with u (40 %" in text
    assert "did not beat the floor" in text
    assert "warn" in levels.values()


def test_verdicts_of_a_good_model_are_all_ok():
    said = verdicts(
        ["y"],
        ["u"],
        _rows([0.02]),
        [0.12],
        np.array([0.04]),
        np.array([[0.02]]),
        25,
        stable=True,
        gain_ratio=1.05,
    )
    assert {lv for lv, _ in said} == {"ok"}
    assert any("6 times lower" in s for _, s in said)


def test_diagnostics_become_rows_never_printed_dictionaries():
    rows = diagnostic_rows(
        {
            "floor": {"mean": 1.25, "arx": {"lags": [6, 4]}},
            "stages": [{"window": 160}, {"window": 800}],
            "order_selection": {"1": 0.6, "2": 0.0063},
        }
    )
    assert ("floor / mean", "1.25") in rows
    assert ("floor / arx / lags", "6, 4") in rows
    assert ("stages 2 / window", "800") in rows
    assert ("order_selection", "1: 0.6, 2: 0.0063") in rows
    assert not any("{" in v for _, v in rows)


# ------------------------------------------------------------------------ the page
def test_the_report_opens_with_a_summary_and_verdicts(wiener_fit, tmp_path):
    model, u, y = wiener_fit
    page = tmp_path / "r.html"
    rep = ti.report(model, (u[2000:], y[2000:]), page, title="Wiener <b>")
    text = page.read_text()
    assert text.index("<h2>Summary</h2>") < text.index("<h2>Verdict</h2>") < text.index("<img")
    assert "It beats its own linear model on y" in text  # the class: a cubic after a filter
    for heading in (
        "Comparison",
        "Linearisation at rest",
        "Candidates the fit weighed",
        "Parameters with standard errors",
        "Diagnostics",
    ):
        assert f"<h2>{heading}</h2>" in text
    assert text.count("<img") == 6  # record, spectrum, k-step, residuals, Bode, poles and zeros
    assert "Wiener &lt;b&gt;" in text
    assert "{'" not in text  # no printed dictionary anywhere
    assert rep.rows[0]["free_run_nrmse"] < 0.1
    assert model.report((u[2000:], y[2000:]), tmp_path / "m.html").rows == rep.rows


def test_report_refuses_what_it_cannot_write(wiener_fit, tmp_path):
    model, u, y = wiener_fit
    with pytest.raises(DataError, match="ending in .html"):
        ti.report(model, (u, y), tmp_path / "r.png")
    with pytest.raises(DataError, match="needs measured outputs"):
        ti.report(model, ti.Record.from_data(u), tmp_path / "r.html")


# ------------------------------------------------------------------------ compare
def test_compare_ranks_models_on_one_record(wiener_fit):
    model, u, y = wiener_fit
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lin = ti.TaylorIOModel(n_states=1, degrees=(1,), branches=None, max_iter=10).fit(
            u[:2000], y[:2000]
        )
    c = ti.compare((u[2000:], y[2000:]), model, lin, labels=["cubic", "linear fit"], linear=True)
    assert [r["model"] for r in c.rows] == ["cubic", "linear fit", "linear start"]
    fit = {r["model"]: r["fit_percent"] for r in c.rows}
    assert fit["cubic"] > fit["linear fit"] + 5  # the cubic is what the class needs
    assert c.best() == "cubic"
    assert "cubic" in str(c) and "fit %" in str(c)
    with pytest.raises(DataError, match="distinct labels"):
        ti.compare((u, y), model, lin, labels=["a", "a"])
    with pytest.raises(DataError, match="init_window must be between"):
        ti.compare((u[:50], y[:50]), model, init_window=50)
    with pytest.raises(DataError, match="at least one fitted model"):
        ti.compare((u, y))


# ---------------------------------------------------------------- standard errors
@pytest.mark.filterwarnings("ignore::taylorid.exceptions.FloorWarning")  # ties at the noise
def test_standard_errors_match_the_spread_over_noise_realisations():
    """An output-error model the data identify: y = x + e, x[k+1] = 0.7 x + 0.5 u.

    The Gauss-Newton standard error of the pole coefficient (scale-free) and of the
    input's (in user units) agrees with the spread of 30 estimates over noise
    realisations on one input within a factor 2 (held-out early stopping shrinks
    the spread a little: measured 0.6 to 0.9 of the standard error).
    """
    N = 600
    u = np.random.default_rng(100).standard_normal(N)
    x = _first_order(u)
    est, se = [], []
    for seed in range(30):
        y = x + 0.1 * np.random.default_rng(seed).standard_normal(N)
        m = ti.TaylorIOModel(
            structure="lagged",
            lags=(1, 2),
            degrees=(1,),
            feedthrough=False,
            branches=None,
            include_bias=False,
            prune=False,
            term_selection=None,
        ).fit(u, y)
        t = m.parameter_table()
        gain = m.system_.y_scale[0] / m.system_.u_scale[0]
        est.append([t[0]["value"], t[1]["value"] * gain])
        se.append([t[0]["stderr"], t[1]["stderr"] * gain])
    est, se = np.array(est), np.array(se)
    np.testing.assert_allclose(est.mean(0), [0.7, 0.5], atol=0.01)
    ratio = est.std(0, ddof=1) / se.mean(0)
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio


def test_summary_and_parameter_table_read_back_from_the_file(wiener_fit, tmp_path):
    model, _, _ = wiener_fit
    table = model.parameter_table()
    assert len(table) == model.system_.n_params
    assert all(r["stderr"] > 0 for r in table)
    text = model.summary()
    n = model.system_.n_states
    assert text.startswith(f"TaylorIOModel: discrete time, {n} state")
    assert "input u, output y" in text.splitlines()[0]
    assert "(±" in text and "floor: beats the mean" in text
    assert "0.0000 " not in text
    model.save(tmp_path / "m.json")
    back = ti.load_model(tmp_path / "m.json")
    assert back.parameter_table() == table
    raw = json.loads((tmp_path / "m.json").read_text())
    assert "Infinity" not in (tmp_path / "m.json").read_text()
    assert raw is not None


def test_a_model_without_standard_errors_says_why(wiener_fit):
    model, _, _ = wiener_fit
    built = ti.TaylorIOModel.from_system(model.system_)
    with pytest.raises(DataError, match="No standard errors"):
        built.parameter_table()
    assert "(±" not in built.summary()  # the equations without them


# ------------------------------------------------------------------- equations
def test_equations_of_scaled_models_print_no_zero_terms(wiener_fit):
    model, _, _ = wiener_fit
    assert "0.0000 " not in model.equations()
    assert "0.0000 " not in model.system_.equations("text", 4)


def test_a_pruned_model_is_named_by_the_branches_it_kept():
    from taylorid.latent._prune import _renamed

    class Form:
        def __init__(self, kinds):
            self.branch_kinds = kinds

    name = "taylor + 3 tanh branches"
    assert _renamed(name, Form(("tanh",) * 3), Form(("tanh",))) == "taylor + 1 tanh branch"
    assert _renamed(name, Form(("tanh",) * 3), Form(())) == "taylor"
    assert _renamed(name, Form(("tanh",) * 3), Form(("tanh",) * 3)) == name


def test_block_rows_is_the_subspace_name_and_old_files_read(wiener_fit, tmp_path):
    model, _, _ = wiener_fit
    assert "block_rows" in model.get_params() and "horizon" not in model.get_params()
    path = tmp_path / "m.json"
    model.set_params(block_rows=12).save(path)
    doc = json.loads(path.read_text())
    params = doc["model"]["params"]
    params["horizon"] = params.pop("block_rows")  # a file written before the rename
    path.write_text(json.dumps(doc))
    assert ti.load_model(path).block_rows == 12


def test_a_measured_state_model_gets_its_own_report(tmp_path):
    from taylorid.studies.systems import Duffing

    t = np.linspace(0, 20, 2001)
    sim = Duffing().simulate(t, 0.8 * np.sin(0.7 * t), x0=[0.5, 0.0])
    model = ti.TaylorModel(degrees=(1, 3)).fit(sim.x, sim.u, t=t)
    page = tmp_path / "state.html"
    rep = model.report((sim.x, sim.u, t), page)
    text = page.read_text()
    assert rep.rows[0]["free_run_nrmse"] < 1e-3
    assert "Coefficients with 95 % confidence intervals" in text
    assert "{'" not in text  # diagnostics as a table here too
    with pytest.raises(DataError, match=r"\(x, u, t\)"):
        ti.report(model, (sim.x, sim.u), tmp_path / "bad.html")
