"""Silverbox's measured figures: `run_benchmark` on ../shared/data/silverbox.

The threshold is the figure measured with ``taylorid benchmark silverbox`` plus a
margin, so a regression fails; the published figures are in its SOURCE.md.
"""


def test_silverbox_measured_figures(benchmark_run):
    res, ours, linear = benchmark_run("silverbox")
    # measured: 0.211 / 0.255 / 0.204 mV (the cubic with three tanh branches; the cubic
    # alone 0.227 / 0.263 / 0.233); linear 6.95 / 14.4 / 6.59 mV
    assert ours["multisine"] < 0.24 and ours["arrow_full"] < 0.28
    assert ours["arrow_no_extrapolation"] < 0.24
    assert 6.0 < linear["multisine"] < 8.0  # our linear model matches the published LTI figure
    assert not res.info["chosen"].startswith("taylorid linear")
    assert res.models[res.info["chosen"]].n_states_ == 2  # chosen on estimation data
