"""Bouc-Wen's measured figures: `run_benchmark` on ../shared/data/bouc_wen.

The threshold is the figure measured with ``taylorid benchmark bouc_wen`` plus a margin,
so a regression fails; the published figures are in its SOURCE.md.
"""


def test_bouc_wen_measured_figures(benchmark_run):
    res, bw, bw_linear = benchmark_run("bouc_wen")
    # measured 3.65e-6 (multisine, the model's periodic steady state: the test is one
    # steady-state period) / 5.43e-6 m with three tanh branches and a hysteresis state
    # beside the cubic (its held-out error 0.46 times that of the cubic with branches, a
    # choice on the halving rule's edge; that one reaches 1.06e-5 / 6.75e-6); the cubic
    # alone 7.84e-5 / 6.29e-5; linear 1.50e-4 / 1.68e-4. Both branched models stay under
    # decoupled PNLSS's 1.87e-5 and the 3e-5
    assert bw["multisine"] < 1.5e-5 and bw["sinesweep"] < 1.2e-5
    assert bw["sinesweep"] < 0.1 * bw_linear["sinesweep"]
    chosen = res.models[res.info["chosen"]]
    # three latent states chosen on estimation data, beside a hysteresis state if kept
    assert chosen.n_states_ - hasattr(chosen.form_, "hysteresis") == 3
