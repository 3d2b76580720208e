"""
A model from inputs and outputs alone
=====================================

Only the input and the output of a nonlinear system are logged. `TaylorIOModel`
starts from a linear subspace model, fits the Taylor terms to its estimated
states, then minimises the simulation error with exact gradients. Its free run
on a separate record, from the state estimated on the first samples, is
compared with the measurement.
"""

import matplotlib.pyplot as plt
import numpy as np

from taylorid import TaylorIOModel


def system(u):
    x = np.zeros(2)
    y = np.empty(len(u))
    for k in range(len(u)):
        y[k] = x[0]
        x = np.array([0.8 * x[0] + 0.3 * x[1], -0.3 * x[0] + 0.8 * x[1] + u[k] - 0.2 * x[0] ** 3])
    return y


rng = np.random.default_rng(5)
u = 0.3 * rng.standard_normal(4000)
y = system(u)
model = TaylorIOModel(n_states=2, max_iter=30).fit(u[:3000], y[:3000])
print(model.equations(precision=3))

sim = model.simulate(u[3000:], y=y[3000:], init_window=10)
rmse = np.sqrt(np.mean((sim.y[10:, 0] - y[3010:]) ** 2))
print(f"free-run RMSE on the test record: {rmse:.2e} (output std {y.std():.2f})")

fig, ax = plt.subplots(figsize=(7, 3))
ax.plot(y[3000:3300], "k", label="measured")
ax.plot(sim.y[:300, 0], "r--", label="simulated")
ax.set_xlabel("sample")
ax.legend()
fig.tight_layout()
