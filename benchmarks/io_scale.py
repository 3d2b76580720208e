"""Input-output fits on long records: in this process against a 2-worker Dask `LocalCluster`.

A synthetic record (a Duffing-like map, the input-output tests' system, with a
uniform input and output noise) of ``--samples`` samples is fitted twice with
the same settings (2 states, degrees 1-3, ``--max-iter`` iterations per stage):

- from NumPy arrays: the windows' Gauss-Newton sums in this process, chunk by
  chunk (`taylorid.simulation._sums.WindowSums`);
- from Dask arrays under a ``dask.distributed`` client of 2 worker processes of
  one thread each: the chunks scattered once, their sums reduced on the workers.

It prints both times and their ratio, the number of chunks, each worker's peak
memory, this process's peak memory, and that both fits give the same held-out
error. Everything but the sums (the subspace start, the held-out and stress-test
simulations) runs in this process in both fits.

    python benchmarks/io_scale.py [--samples 1e6] [--max-iter 10]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
from run import peak_rss_mb  # a script beside this one (a spawned worker has its path)

from taylorid import TaylorIOModel


def record(K: int) -> tuple[np.ndarray, np.ndarray]:
    """The Duffing-like map of the tests, driven by a uniform input, with output noise."""
    rng = np.random.default_rng(0)
    u = rng.uniform(-0.6, 0.6, size=K)  # 0.7 escapes once in 10^7 samples
    y = np.empty(K)
    try:
        from numba import njit
    except ImportError:  # a slower loop, same numbers
        njit = None
    step = _loop if njit is None else njit(cache=False)(_loop)
    step(u, y)
    return u, y + 0.003 * rng.normal(size=K)


def _loop(u: np.ndarray, y: np.ndarray) -> None:
    a = b = 0.0
    for k in range(len(u)):
        y[k] = a
        a, b = 0.8 * a + 0.3 * b, -0.3 * a + 0.8 * b + u[k] - 0.2 * a**3


def fit(u, y, max_iter: int) -> tuple[TaylorIOModel, float]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        model = TaylorIOModel(n_states=2, degrees=(1, 2, 3), branches=None, max_iter=max_iter)
        model.fit(u, y)
        return model, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=float, default=1e6)
    ap.add_argument("--max-iter", type=int, default=10)
    args = ap.parse_args()
    try:
        import dask.array as da
        from dask.distributed import Client, LocalCluster
    except ImportError:
        print("skipped: needs taylorid[dask]")
        return
    K = int(args.samples)
    u, y = record(K)
    local, t_local = fit(u, y, args.max_iter)
    mem_local = peak_rss_mb()
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        with Client(cluster) as client:
            U, Y = da.from_array(u, chunks=K // 8), da.from_array(y, chunks=K // 8)
            dist, t_dist = fit(U, Y, args.max_iter)
            workers = client.run(peak_rss_mb)
    d = dist.diagnostics_
    stages = [(s["window"], s["windows"], s["chunks"]) for s in d["candidates"]["taylor"]["stages"]]
    print(f"samples {K}, parameters {dist.form_.n_params}, max_iter {args.max_iter}")
    print(f"taylor stages (window, windows, chunks): {stages}")
    print(f"in this process: {t_local:.1f} s, peak memory {mem_local:.0f} MB")
    print(f"2-worker LocalCluster: {t_dist:.1f} s = {t_dist / t_local:.2f} x in process")
    print("  peak memory per worker: " + ", ".join(f"{v:.0f} MB" for v in workers.values()))
    print(f"  windows ran on: {d['window_sums']}")
    a, b = local.diagnostics_["held_out_mse"], d["held_out_mse"]
    print(
        f"held-out MSE: in process {a:.6g}, on the cluster {b:.6g} (relative {abs(a - b) / a:.1e})"
    )


if __name__ == "__main__":
    main()
