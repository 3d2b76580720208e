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
    # measured 0.609 V with the lagged form (2, 2), the state form's linear model 0.621 (the
    # bar of the generalisation issue is 0.40; NLSS2 0.34, the grey-box 0.19)
    assert ours["validation"] < 0.64
    assert ours["validation"] <= linear["validation"] * (1 + 1e-9)


def test_cascaded_tanks_state_form_loses_to_its_arx_so_the_lagged_form_is_fitted(shared_data):
    """The overflow and the square-root outflows: no state-form candidate beats a
    least-squares ARX on the held-out blocks (measured: held-out MSE 0.0787 at 2 states,
    kept by the order scan below the search's 3 (0.0886; 1 state 0.109), against the
    ARX's 0.0684), so the lagged form is fitted too, at the ARX's lags (3, 8), at (2, 2)
    and at (4, 4) (0.0494, 0.0449, 0.0588). (2, 2) is returned: it beats the floor, and
    nothing warns of it."""
    b = load_benchmark("cascaded_tanks", shared_data / "cascaded_tanks")
    rec = b.train[0]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = TaylorIOModel().fit(rec.u, rec.y, dt=rec.ts)
    floor = model.diagnostics_["floor"]
    said = [w for w in caught if issubclass(w.category, FloorWarning)]
    sel = model.diagnostics_["selection"]
    assert sel["forms"]["state"] > floor["arx"]["held_out_mse"]  # the state form lost to it
    assert set(sel["forms"]) == {"state", "lagged (3, 8)", "lagged (2, 2)", "lagged (4, 4)"}
    assert sel["form"] == min(sel["forms"], key=sel["forms"].get) != "state"
    assert sel["forms"][sel["form"]] < 0.9 * sel["forms"]["state"]
    assert sel["chosen"].startswith(sel["form"] + ": ") and sel["chosen"] in model.candidates_
    assert "linear" in model.candidates_  # the state form's candidates stay, under their names
    assert floor["beaten"] and not said
    assert np.isfinite(floor["arx"]["held_out_mse"]) and floor["mean"] > floor["model"]
    # the state form's own model stays a candidate, itself and not the lagged one
    state = model.candidates_[sel["state_chosen"]]
    assert state is not model and not state.diagnostics_["selection"]["chosen"].startswith("lag")
    assert state.n_states_ == 2  # the tanks' two levels
    scan = state.diagnostics_["order_descent"]
    assert scan["chosen"] == 2 and set(scan) == {"1", "2", "3", "chosen"}
