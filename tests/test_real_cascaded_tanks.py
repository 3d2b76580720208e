"""The cascaded tanks' measured figures: `run_benchmark` on ../shared/data/cascaded_tanks.

The threshold is the figure measured with ``taylorid benchmark cascaded_tanks`` plus a
margin, so a regression fails; the published figures are in its SOURCE.md.
"""

import warnings

import numpy as np

from taylorid import TaylorIOModel
from taylorid.exceptions import FloorWarning
from taylorid.studies.datasets import load_benchmark


def test_cascaded_tanks_measured_figures(benchmark_run):
    _, ours, linear = benchmark_run("cascaded_tanks")
    # measured 0.620 V, its linear model 0.621 (the bar of the generalisation issue is 0.40;
    # NLSS2 0.34, the grey-box 0.19). A short record: its order chosen among whole fits
    assert ours["validation"] < 0.65
    assert ours["validation"] <= linear["validation"] * (1 + 1e-9)


def test_cascaded_tanks_fit_says_it_does_not_beat_its_arx(shared_data):
    """The overflow and the square-root outflows: no state-form candidate beats a
    least-squares ARX on the held-out blocks, and the fit says so instead of returning
    its model silently (measured: held-out MSE 0.0886 against the ARX's 0.0684)."""
    b = load_benchmark("cascaded_tanks", shared_data / "cascaded_tanks")
    rec = b.train[0]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = TaylorIOModel().fit(rec.u, rec.y, dt=rec.ts)
    floor = model.diagnostics_["floor"]
    said = [w for w in caught if issubclass(w.category, FloorWarning)]
    assert floor["beaten"] == (not said)
    assert not floor["beaten"] and "least-squares ARX" in str(said[0].message)
    assert np.isfinite(floor["arx"]["held_out_mse"]) and floor["mean"] > floor["model"]
