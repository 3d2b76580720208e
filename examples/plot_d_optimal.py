"""
Samples that maximise det A
===========================

The paper solves a square system of L samples and concludes that the samples
should maximise ``|det A|``, without an algorithm. `taylorid.design.sampling.d_optimal`
maximises it (a greedy start, then exchanges); here it is compared with
successive and random samples of the same candidates, by ``log10|det A|`` (the
determinants themselves underflow).
"""

import matplotlib.pyplot as plt
import numpy as np

from taylorid import MonomialLibrary
from taylorid.design.sampling import contiguous, d_optimal, log10_abs_det, random

rng = np.random.default_rng(0)
z = rng.standard_normal((20_000, 6))
theta = MonomialLibrary(degrees=(1, 3)).build(6).transform(z)
L = theta.shape[1]

figures = {
    "successive": log10_abs_det(theta, contiguous(len(theta), L)),
    "best of 50 random": max(
        log10_abs_det(theta, random(len(theta), L, seed=s)) for s in range(50)
    ),
    "d_optimal": log10_abs_det(theta, d_optimal(theta)),
}
for name, value in figures.items():
    print(f"{name:>18}: log10|det A| = {value:8.1f}")

fig, ax = plt.subplots(figsize=(6, 2.5))
ax.barh(list(figures), list(figures.values()), color=["0.6", "0.6", "tab:red"])
ax.set_xlabel("log10 |det A| (columns scaled to unit norm)")
fig.tight_layout()
