"""Bouc-Wen's measured figures: `run_benchmark` on ../shared/data/bouc_wen.

The threshold is the figure measured with ``taylorid benchmark bouc_wen`` plus a margin,
so a regression fails; the published figures are in its SOURCE.md.
"""


def test_bouc_wen_measured_figures(benchmark_run):
    res, bw, bw_linear = benchmark_run("bouc_wen")
    # measured 4.77e-5 / 6.90e-6 m with three tanh branches beside the cubic (the cubic
    # alone 9.08e-5 / 6.29e-5; target 3e-5); linear 1.55e-4 / 1.68e-4
    assert bw["multisine"] < 5.5e-5 and bw["sinesweep"] < 1.2e-5
    assert bw["sinesweep"] < 0.1 * bw_linear["sinesweep"]
    assert res.models[res.info["chosen"]].n_states_ == 3  # the hysteresis is a state
