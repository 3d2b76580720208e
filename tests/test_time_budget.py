"""A fit's time budget: what it skips once spent, what it keeps, and that unspent it changes
nothing. The budget's clock is replaced here, so no test depends on the machine's speed."""

import subprocess
import sys
import warnings

import numpy as np
import pytest

import taylorid as ti
from taylorid.exceptions import BudgetWarning, DataError
from taylorid.latent import _budget


@pytest.fixture(scope="module")
def record(duffing_record):
    return duffing_record


def _clock(readings):
    """A clock that reads ``readings`` in turn, then stays at its last one."""
    it = iter(readings)
    last = [0.0]

    def read() -> float:
        last[0] = next(it, last[0])
        return last[0]

    return read


def _fit(u, y, **params):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = ti.TaylorIOModel(**params).fit(u, y)
    return model, [w for w in caught if issubclass(w.category, BudgetWarning)]


def test_a_spent_budget_skips_what_the_fit_can_do_without_and_says_what(
    record, monkeypatch, tmp_path
):
    """The clock jumps past the budget after the ledger opens: the first candidate is
    scored from its start, everything else is skipped and named, and the model is whole."""
    u, y = record
    monkeypatch.setattr(_budget, "clock", _clock([0.0, 1e9]))
    model, warned = _fit(u, y, n_states=2, degrees=(1, 3), time_budget=60)
    d = model.diagnostics_
    skipped = d["time_budget"]["skipped"]
    assert skipped[0] == "linear: stage 1"  # not one round: the linear start itself
    assert "the candidate 'taylor'" in skipped
    assert any(s.startswith("pruning") for s in skipped) or d["pruning"]["groups"] == 0
    assert "the standard errors" in skipped
    assert d["uncertainty"]["stderr"] is None and "time budget" in d["uncertainty"]["reason"]
    assert list(d["candidates"]) == ["linear"] and d["selection"]["chosen"] == "linear"
    assert d["candidates"]["linear"]["stages"] == []
    assert len(warned) == 1 and "The time budget of 60 s was spent" in str(warned[0].message)
    assert "the candidate 'taylor'" in str(warned[0].message)
    # the linear start still simulates the record far better than its mean
    sim = model.predict(u, y, init_window=20)
    assert np.mean((sim[20:, 0] - y[20:]) ** 2) < 0.1 * np.var(y)
    path = tmp_path / "m.json"
    model.save(path)
    back = ti.load_model(path)
    assert back.time_budget == 60 and back.diagnostics_["time_budget"]["skipped"] == skipped
    np.testing.assert_array_equal(back.predict(u, y, init_window=20), sim)


def test_the_budget_stops_a_stage_between_rounds_and_the_stage_keeps_them(record, monkeypatch):
    """Three readings before the jump: the ledger's start, the stage's check, the second
    round's check; so the linear candidate's first stage has exactly one round."""
    u, y = record
    monkeypatch.setattr(_budget, "clock", _clock([0.0, 0.0, 0.0, 1e9]))
    model, warned = _fit(u, y, n_states=2, degrees=(1, 3), time_budget=60)
    d = model.diagnostics_
    assert d["time_budget"]["skipped"][0] == "linear: stage 1 after 1 rounds"
    (stage,) = d["candidates"]["linear"]["stages"]
    assert stage["rounds"] == 1 and stage["iterations"] >= 1
    assert d["candidates"]["linear"]["held_out_mse"] < d["floor"]["mean"]
    assert warned


def test_a_budget_the_fit_never_reaches_changes_nothing(record, monkeypatch):
    """A clock that stands still: the fit with a budget is the fit without, to the bit,
    and it records that it skipped nothing and warns of nothing."""
    u, y = record
    params = {"n_states": 2, "degrees": (1, 3), "max_iter": 20}
    free, _ = _fit(u, y, **params)
    monkeypatch.setattr(_budget, "clock", lambda: 0.0)
    budgeted, warned = _fit(u, y, **params, time_budget=1.0)
    np.testing.assert_array_equal(budgeted.theta_, free.theta_)
    a, b = (dict(m.diagnostics_["selection"]) for m in (budgeted, free))
    for sel in (a, b):  # the race's seconds are the machine's; its stages and stops are not
        sel["race"] = {k: (v["stages"], v["stopped"]) for k, v in sel["race"].items()}
    assert a == b
    assert budgeted.diagnostics_["time_budget"]["skipped"] == [] and not warned
    assert "time_budget" not in free.diagnostics_


def test_a_short_records_other_orders_share_the_fits_budget(record, monkeypatch):
    """The order's choice among whole fits on a short record runs inside the first fit's
    ledger: spent when it begins, no other order is fitted, and each skip is named (the
    scan below from one state, where the record holds out two blocks; the ascent)."""
    u, y = record
    from taylorid.latent import _short, _whole

    choosing = []
    real = _whole.choose_short_order

    def choose(*args, **kwargs):
        choosing.append(True)
        return real(*args, **kwargs)

    monkeypatch.setattr(_whole, "choose_short_order", choose)
    monkeypatch.setattr(_budget, "clock", lambda: 1e9 if choosing else 0.0)
    model, warned = _fit(u, y, degrees=(1,), time_budget=60)
    d = model.diagnostics_
    n = model.n_states_
    below = ["the whole fit at 1 state"] if n > 1 and _short.judged_on_two_blocks(model) else []
    assert choosing and list(d["order_ascent"]) == [str(n)]
    assert d["time_budget"]["skipped"] == [*below, f"the whole fit at {n + 1} states"]
    assert len(warned) == 1 and all(step in str(warned[0].message) for step in below)
    assert f"the whole fit at {n + 1} states" in str(warned[0].message)


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), "10", True])
def test_a_budget_that_is_not_a_positive_number_is_refused_before_the_data(bad):
    with pytest.raises(DataError, match=r"time_budget must be a positive number of seconds"):
        ti.TaylorIOModel(time_budget=bad).fit(np.zeros(3), np.zeros(3))


def test_the_command_line_takes_a_budget_and_refuses_a_bad_one(record, tmp_path):
    u, y = record
    data = tmp_path / "d.csv"
    data.write_text(
        "u,y\n" + "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in zip(u, y, strict=True))
    )
    base = [sys.executable, "-m", "taylorid.cli", "fit", str(data), "--input", "u", "--output", "y"]
    out = tmp_path / "m.json"
    bad = subprocess.run([*base, "--time-budget", "0", "-o", str(out)], capture_output=True,
                         text=True)  # fmt: skip
    assert bad.returncode != 0 and "Traceback" not in bad.stderr
    assert "--time-budget takes a positive number of seconds, got 0.0" in bad.stderr
    assert not out.exists()
    wrong = subprocess.run([*base[:4], str(data), "--state", "y", "--input", "u",
                            "--time-budget", "5", "-o", str(out)], capture_output=True,
                           text=True)  # fmt: skip
    assert wrong.returncode != 0 and "--time-budget is for input-output models" in wrong.stderr
    # a nanosecond is spent at the first check, on any machine: everything optional skipped
    ok = subprocess.run([*base, "--states", "2", "--time-budget", "1e-9", "-o", str(out)],
                        capture_output=True, text=True)  # fmt: skip
    assert ok.returncode == 0, ok.stderr
    assert "warning: The time budget of 1e-09 s was spent" in ok.stderr
    back = ti.load_model(out)
    assert back.diagnostics_["selection"]["chosen"] == "linear"
    assert "the standard errors" in back.diagnostics_["time_budget"]["skipped"]
