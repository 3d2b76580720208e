"""Bouc-Wen's measured figures: `run_benchmark` on ../shared/data/bouc_wen.

The threshold is the figure measured with ``taylorid benchmark bouc_wen`` plus a margin,
so a regression fails; the published figures are in its SOURCE.md.
"""


def test_bouc_wen_measured_figures(benchmark_run):
    res, bw, bw_linear = benchmark_run("bouc_wen")
    # measured 4.12e-6 (multisine, the model's periodic steady state: the test is one
    # steady-state period) / 2.82e-6 m with three tanh branches beside the cubic, pruned,
    # the same with one BLAS thread and with two; the cubic alone 3.45e-5 / 1.98e-5;
    # linear 1.50e-4 / 1.66e-4. The fit follows its start's rounding:
    # 3.1-4.8e-6 / 2.8-8.5e-6 over three versions' runs, the hysteresis state kept in
    # some. All under decoupled PNLSS's 1.87e-5 and the 3e-5
    assert bw["multisine"] < 1.5e-5 and bw["sinesweep"] < 1.2e-5
    assert bw["sinesweep"] < 0.1 * bw_linear["sinesweep"]
    chosen = res.models[res.info["chosen"]]
    # three latent states chosen on estimation data, beside a hysteresis state if kept
    assert chosen.n_states_ - hasattr(chosen.form_, "hysteresis") == 3
