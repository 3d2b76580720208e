"""
A mass with friction: the paper's friction structure
=====================================================

A mass on a surface with Coulomb and viscous friction, pushed by a force:
``x' = v``, ``m v' = F - c v - Fc tanh(v / 0.02)`` (Coulomb friction that
switches over 2 cm/s). No finite Taylor series has such a switch, so a polynomial
in ``v`` fits it poorly near ``v = 0``, where the mass sticks and slips. The paper's answer is a named term beside the Taylor
basis: here ``tanh(v / eps)``, a smooth sign, a registered term kind with its exact
derivative, with ``eps`` chosen on a validation record. Both models are fitted by
least squares on measured states, then simulated freely on a record they were
not fitted on.
"""

# %%
import matplotlib.pyplot as plt
import numpy as np
from scipy.integrate import solve_ivp

import taylorid as ti

m, c, Fc = 1.0, 0.4, 0.6


def force(t):
    return 1.2 * np.sin(0.5 * t) + 0.4 * np.sin(1.9 * t)


def simulate(t_end, n):
    t = np.linspace(0, t_end, n)
    sol = solve_ivp(
        lambda tt, s: [s[1], (force(tt) - c * s[1] - Fc * np.tanh(s[1] / 0.02)) / m],
        (0, t_end), [0.0, 0.0], t_eval=t, rtol=1e-9, atol=1e-11, method="LSODA",
    )  # fmt: skip
    return t, sol.y.T, force(t)[:, None]


t, x, u = simulate(60, 6001)  # estimation record
tv, xv, uv = simulate(30, 3001)  # validation record
poly = ti.TaylorModel(degrees=(1, 2, 3), include_bias=True).fit(x, u, t=t)
scores = {}
for eps in (0.005, 0.01, 0.02, 0.05, 0.1):
    cand = ti.TaylorModel(degrees=(1,), extra_terms=[ti.Term("tanh", 1, eps)]).fit(x, u, t=t)
    scores[eps] = cand.score(xv, uv, t=tv)  # one-step R^2 on the validation record
    print(f"eps {eps:<5}: validation R^2 {scores[eps]:.6f}")
best = max(scores, key=scores.get)
fric = ti.TaylorModel(degrees=(1,), extra_terms=[ti.Term("tanh", 1, best)]).fit(x, u, t=t)
print(fric.equations(precision=3, min_contribution=1e-3))

# %%
# Free run on the validation record: the friction term carries the stick-slip.
models = (("cubic", poly), ("friction", fric))
sims = {name: mdl.simulate(uv, t=tv, x0=xv[0]) for name, mdl in models}
for name, sim in sims.items():
    k = len(sim.t)
    err = ti.metrics.nrmse(xv[:k, 1:], sim.x[:, 1:])[0]
    print(f"{name:>9}: free-run NRMSE of the velocity {err:.3f} ({k} of {len(tv)} samples)")
fig, ax = plt.subplots(figsize=(7, 3))
ax.plot(tv, xv[:, 1], "k", lw=1.2, label="measured velocity")
for (name, sim), style in zip(sims.items(), ("b:", "r--"), strict=True):
    ax.plot(sim.t, sim.x[:, 1], style, label=name)
ax.set_xlabel("t [s]")
ax.legend()
fig.tight_layout()
