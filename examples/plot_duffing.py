"""
Identify a forced Duffing oscillator from its states
====================================================

The states and the input of a Duffing oscillator,
``x1' = x2``, ``x2' = -x1 - 0.2 x2 - 0.5 x1^3 + u``, are logged; derivatives
are estimated from them, and a Taylor basis of degrees 1 and 3 is fitted by
least squares. The identified equations are the true ones, and the free run
on a fresh input follows the true system.
"""

import matplotlib.pyplot as plt
import numpy as np

from taylorid import TaylorModel
from taylorid.studies.systems import Duffing

t = np.linspace(0, 40, 8001)
u = 0.8 * np.sin(0.7 * t) + 0.5 * np.sin(2.3 * t)
data = Duffing().simulate(t, u, x0=[0.5, 0.0])

model = TaylorModel(degrees=(1, 3)).fit(data.x, data.u, t=t)
print(model.equations(precision=3, min_contribution=1e-3))

# %%
# Validate on another input: one-step and free-run figures per state.
u_val = 0.6 * np.sin(1.3 * t)
val = Duffing().simulate(t, u_val, x0=[0.0, 0.2])
report = model.validate(val.x, val.u, t)
print(report)

sim = report.simulation
fig, ax = plt.subplots(figsize=(7, 3))
ax.plot(t, val.x[:, 0], "k", label="true")
ax.plot(sim.t, sim.x[:, 0], "r--", label="identified, free run")
ax.set_xlabel("t [s]")
ax.set_ylabel("x1")
ax.legend()
fig.tight_layout()
