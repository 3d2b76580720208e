"""
Predict k steps ahead, and write the validation report
======================================================

A model meant for control is judged by how well it predicts over the horizon a
controller looks ahead, as MATLAB's ``compare(data, sys, k)`` does: the output
``k`` samples ahead from the measurements up to now. `TaylorIOModel.predict`
with ``horizon=k`` runs the model's own extended Kalman filter on its exact
Jacobians up to ``t - k`` and the model open loop from there; a horizon longer
than the record is the free run. `taylorid.validate` prints both, and the HTML
report shows the free run, the k-step curve and the residual analysis.
"""

# %%
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import taylorid as ti


def system(u):
    """A Duffing-like map: y is the first state."""
    x = np.zeros(2)
    y = np.empty(len(u))
    for k in range(len(u)):
        y[k] = x[0]
        x = np.array([0.8 * x[0] + 0.3 * x[1], -0.3 * x[0] + 0.8 * x[1] + u[k] - 0.2 * x[0] ** 3])
    return y


rng = np.random.default_rng(3)
u = 0.3 * rng.standard_normal(3000)
y = system(u) + 0.01 * rng.standard_normal(3000)  # measured with noise
model = ti.TaylorIOModel(n_states=2, degrees=(1, 3), max_iter=30).fit(u[:2000], y[:2000])
report = ti.validate(model, u[2000:], y[2000:], init_window=10, horizons=(1, 5, 20))
print(report)

# %%
# The prediction error against the horizon: one step ahead the filter follows
# the measurement noise; far ahead the prediction is the free run.
horizons = [1, 2, 5, 10, 20, 50, 100]
truth = system(u)[2000:]
errors = [
    ti.metrics.nrmse(truth[10:, None], model.predict(u[2000:], y[2000:], horizon=h)[10:])[0]
    for h in horizons
]
free = ti.metrics.nrmse(truth[10:, None], model.predict(u[2000:], y[2000:], init_window=10)[10:])[0]
fig, ax = plt.subplots(figsize=(7, 3))
ax.semilogx(horizons, errors, "o-", label="k-step prediction")
ax.axhline(free, ls=":", color="k", label="free run")
ax.set_xlabel("horizon [samples]")
ax.set_ylabel("NRMSE against the noise-free output")
ax.legend()
fig.tight_layout()

# %%
# The self-contained HTML report (what ``taylorid validate MODEL DATA --report
# r.html`` writes): a summary and a verdict in words on top, then the figures,
# embedded, so that no network is needed to open it.
path = Path(tempfile.mkdtemp()) / "report.html"
ti.report(model, (u[2000:], y[2000:]), path, init_window=10, title="k-step example")
print(f"wrote {path.name}: {path.stat().st_size // 1024} KiB")
