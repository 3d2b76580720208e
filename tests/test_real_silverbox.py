"""Silverbox's measured figures: `run_benchmark` on ../shared/data/silverbox.

The threshold is the figure measured with ``taylorid benchmark silverbox`` plus a
margin, so a regression fails; the published figures are in its SOURCE.md.
"""


def test_silverbox_measured_figures(benchmark_run):
    res, ours, linear = benchmark_run("silverbox")
    # measured: 0.209 / 0.223 / 0.205 mV (the cubic with three tanh branches, pruned to
    # 45 parameters; the cubic alone 0.224 / 0.412 / 0.225); linear 6.95 / 14.4 / 6.59 mV
    assert ours["multisine"] < 0.24 and ours["arrow_full"] < 0.28
    assert ours["arrow_no_extrapolation"] < 0.24
    assert 6.0 < linear["multisine"] < 8.0  # our linear model matches the published LTI figure
    assert not res.info["chosen"].startswith("taylorid linear")
    assert res.models[res.info["chosen"]].n_states_ == 2  # chosen on estimation data
