"""EMPS's measured figures: `run_benchmark` on ../shared/data/emps.

The threshold is the figure measured with ``taylorid benchmark emps`` plus a margin, so
a regression fails; the published figures are in its SOURCE.md.
"""


def test_emps_measured_figures(benchmark_run):
    res, ours, linear = benchmark_run("emps")
    # measured 4.97 mm (the cubic), linear 20.4 (target 3.0). Held-out blocks started from
    # their own first samples chose a branch model that drifts to 51 mm: the held-out
    # score now runs each record whole, so the drift of this integrating plant counts
    assert ours["pulses"] < 5.5
    assert ours["pulses"] < 0.5 * linear["pulses"]
    # the branches start no worse on held-out data than the cubic they extend (weights of
    # 1e-3 made this integrating plant's start drift, and its refinement reach 76 mm)
    branched = res.info["held_out_mse"]["taylorid taylor + 3 tanh branches"]
    assert branched < 10 * res.info["held_out_mse"]["taylorid latent state, degrees (1, 2, 3)"]
