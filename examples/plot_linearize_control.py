"""
Linearise, design a controller, check it on the nonlinear model
===============================================================

A fitted `TaylorSystem` linearises at an operating point from its exact
Jacobians (`TaylorSystem.linearize`), and hands itself to python-control
(`TaylorSystem.to_control`). Here a state-feedback regulator is designed by LQR
on the linear model at rest and then run on the identified nonlinear model,
whose cubic stiffness the linear design did not see.
"""

# %%
import control
import matplotlib.pyplot as plt
import numpy as np

import taylorid as ti


def system(u):
    x = np.zeros(2)
    y = np.empty(len(u))
    for k in range(len(u)):
        y[k] = x[0]
        x = np.array([0.8 * x[0] + 0.3 * x[1], -0.3 * x[0] + 0.8 * x[1] + u[k] - 0.2 * x[0] ** 3])
    return y


rng = np.random.default_rng(7)
u = 0.3 * rng.standard_normal(3000)
model = ti.TaylorIOModel(n_states=2, degrees=(1, 3), max_iter=30).fit(u, system(u))
sysm = model.system_
lin = sysm.linearize()  # at the rest state for zero input
print("open-loop poles", np.round(lin.poles(), 3))

# %%
# LQR on the linear model (python-control), in the model's state coordinates.
K, _, closed = control.dlqr(lin.A, lin.B, np.eye(2), 1.0)
print("closed-loop poles (linear design)", np.round(closed, 3))
# python-control's own linearisation of the nonlinear system agrees with ours
ours = sysm.to_control().linearize(lin.x0, lin.u0)
print("python-control linearize agrees:", bool(np.allclose(ours.A, lin.A, atol=1e-6)))

# %%
# The same gain on the nonlinear model, from an initial state far enough out
# for the cubic term to matter.
x0 = lin.x0 + np.array([3.0, -2.0])
steps = 40
x_nl, x_lin = np.empty((steps, 2)), np.empty((steps, 2))
x_nl[0] = x_lin[0] = x0
for k in range(steps - 1):
    x_nl[k + 1] = sysm.f(0, x_nl[k], -K @ (x_nl[k] - lin.x0))
    x_lin[k + 1] = lin.x0 + (lin.A - lin.B @ K) @ (x_lin[k] - lin.x0)
fig, ax = plt.subplots(figsize=(7, 3))
ax.plot(x_lin[:, 0], "k", label="linear model, state 1")
ax.plot(x_nl[:, 0], "r--", label="nonlinear model, state 1")
ax.set_xlabel("sample")
ax.set_ylabel("state (model coordinates)")
ax.legend()
fig.tight_layout()
print("nonlinear closed loop settles:", bool(np.abs(x_nl[-1] - lin.x0).max() < 1e-2))
