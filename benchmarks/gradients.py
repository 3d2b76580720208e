"""Time per Jacobian of the simulation error: forward differences against exact sensitivities.

A measured-state Silverbox model (y[k+1] from y[k], y[k-1], u[k], u[k-1];
degrees 1 and 3 plus a constant, 25 parameters) on 16384 samples: its Jacobian by
forward differences (one simulation per parameter, timed here as the baseline),
then exactly by `refine_simulation_error`'s forward sensitivities, then the same
lagged structure and parameter count through `taylorid.dynamics.simulate_windows`,
once as one long run and once as 64 windows of 256.

    python benchmarks/gradients.py --data ../shared/data/silverbox
"""

import argparse
import time
import warnings

import numpy as np

from taylorid.basis import MonomialLibrary
from taylorid.dynamics import LaggedStructure, simulate_windows
from taylorid.state import TaylorModel
from taylorid.state._refine import _structure, simulate_sensitivities
from taylorid.studies.datasets import load_benchmark

K, W = 16384, 256


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="the Silverbox folder (SNLS80mV.mat)")
    bench = load_benchmark("silverbox", ap.parse_args().data)
    y, u = bench.train[0].y, bench.train[0].u[:, 0]
    X = np.column_stack([y[1 : K + 1], y[:K]])
    U = np.column_stack([u[1 : K + 1], u[:K]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        old = TaylorModel(degrees=(1, 3), include_bias=True, time="discrete").fit(X, U)
    mask = np.zeros_like(old.coef_, dtype=bool)
    mask[0] = old.coef_[0] != 0
    structure = _structure(old, mask)
    th = structure.pack(structure.F0, structure.G0)
    P = len(th)

    def forward_differences() -> None:
        for j in range(P + 1):
            e = np.zeros(P)
            if j:
                e[j - 1] = 1e-6
            simulate_sensitivities(structure, th + e, X[0], U, bench.ts, jacobian=False)

    _, t_fd = timed(forward_differences)
    _, t_exact = timed(lambda: simulate_sensitivities(structure, th, X[0], U, bench.ts))

    lib = MonomialLibrary((0, 1, 3)).build(4)
    L = lib.n_output_features_
    form = LaggedStructure(
        2, 2, 1, 1, lib, np.zeros((1, L)), np.ones((1, L), bool), feedthrough=False
    )
    theta = np.full(L, 1e-3)
    theta[1:3] = (1.5, -0.8)
    uu = u[:K, None]
    _, t_one = timed(
        lambda: simulate_windows(form, theta, np.zeros((1, form.n)), uu[None], sensitivities=True)
    )
    B = K // W
    x0 = np.zeros((B, form.n))
    _, t_win = timed(
        lambda: simulate_windows(form, theta, x0, uu[: B * W].reshape(B, W, 1), sensitivities=True)
    )
    print(f"parameters: measured-state model {P}, lagged structure {L}; {K} samples")
    print(f"forward differences, {P + 1} simulations: {t_fd:.3f} s per Jacobian")
    print(
        f"exact sensitivities (refine_simulation_error): {t_exact:.3f} s = "
        f"{t_fd / t_exact:.1f}x faster"
    )
    print(f"exact sensitivities, one {K}-sample run: {t_one:.3f} s = {t_fd / t_one:.1f}x faster")
    print(f"exact sensitivities, {B} windows of {W}: {t_win:.3f} s = {t_fd / t_win:.1f}x faster")


if __name__ == "__main__":
    main()
