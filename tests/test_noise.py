"""From noisy logs: every estimator against plain finite differences (issue: noisy logs).

Thresholds come from measured figures (``taylorid noise-study``, 10 s records
here), with margins, so a regression fails but noise in the numbers does not.
"""

import numpy as np
import pytest

from taylorid.studies.paper import noise_study


@pytest.fixture(scope="module")
def study():
    res = noise_study(
        noise_levels=(0.01, 0.05),
        estimators=("fd", "savgol", "kalman", "whittaker", "integral"),
        duration=10.0,
    )
    return {(r["noise"], r["estimator"]): r for r in res.rows}


def test_all_free_runs_complete_at_1_and_5_percent(study):
    for key, r in study.items():
        assert r["free_run_success"], key
        assert r["free_run_seconds"] >= 5.0


def test_smoothing_estimators_beat_finite_differences_on_derivatives(study):
    for name in ("savgol", "kalman", "whittaker"):
        for noise in (0.01, 0.05):
            fd = study[(noise, "fd")]["deriv_nrmse_1"]
            assert study[(noise, name)]["deriv_nrmse_1"] < 0.2 * fd, (name, noise)
    # whittaker (the default for uniform sampling) to a few percent at 5 % noise
    assert study[(0.05, "whittaker")]["deriv_nrmse_1"] < 0.1
    assert study[(0.05, "whittaker")]["deriv_nrmse_2"] < 0.05


def test_best_clearly_beats_finite_differences_at_5_percent(study):
    fd = study[(0.05, "fd")]
    best_free = min(
        study[(0.05, n)]["free_run_nrmse_th1"]
        for n in ("kalman", "whittaker", "integral", "savgol")
    )
    assert best_free < 0.5 * fd["free_run_nrmse_th1"]
    assert study[(0.05, "integral")]["free_run_nrmse_th1"] < 0.5 * fd["free_run_nrmse_th1"]
    for i in (1, 2, 3):
        best_one = min(
            study[(0.05, n)][f"one_step_nrmse_{i}"] for n in ("kalman", "whittaker", "integral")
        )
        assert best_one < 0.5 * fd[f"one_step_nrmse_{i}"]


def test_figures_at_one_percent_are_small(study):
    for name in ("whittaker", "integral", "kalman"):
        r = study[(0.01, name)]
        assert r["free_run_nrmse_th1"] < 0.05, name
        assert max(r[f"one_step_nrmse_{i}"] for i in range(1, 5)) < 0.05, name
    assert np.isnan(study[(0.01, "integral")]["deriv_nrmse_1"])  # no derivative estimated
