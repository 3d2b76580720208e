"""Input-output fit against a plain NumPy polynomial NARX, in one process: where the time goes.

Silverbox's estimation record (``--data``, default ``../shared/data/silverbox``) and
Wiener-Hammerstein 2009's (``--wiener-hammerstein``; 100,000 samples), each with the
share of the fit's seconds that went to the start, each candidate and pruning:

- the baseline, a NumPy polynomial NARX: 4 output and 4 input lags plus ``u[k]``,
  every monomial up to degree 3 over the 9 regressors (220 columns), one
  ``numpy.linalg.lstsq``, timed here as the best of 3;
- `TaylorIOModel` with the benchmark's settings, timed once, with each stage's
  iterations, Jacobians, seconds per iteration, and the cost of one Jacobian
  against one simulation of the same windows;
- Bouc-Wen's whole fit as its benchmark runs it (``--bouc-wen``, default
  ``../shared/data/bouc_wen``; every candidate, the order search and pruning), against
  issue 21's 40 s;
- the lagged form on the NARX's regressors (lags (4, 5) with ``u[k]``, degrees
  1 to 3, FROLS, tanh branches), refined by simulation error, timed with the
  compiled kernel and with the NumPy path.

    OPENBLAS_THREAD_TIMEOUT=4 python benchmarks/io_fit.py [--data ...] [--bouc-wen ...]
        [--state-only]

(NumPy is imported here before taylorid, so the variable that `import taylorid` sets
for OpenBLAS must come from the environment: ``make bench`` sets it.)
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from taylorid import MonomialLibrary, Record, TaylorIOModel
from taylorid.dynamics import make_windows, simulate_windows
from taylorid.simulation._kernels import active_kernel, use_kernel
from taylorid.solvers._lm import residual_sums
from taylorid.studies.benchmarks import SHARED, run_benchmark
from taylorid.studies.datasets import load_benchmark


def narx_fit(u: np.ndarray, y: np.ndarray) -> float:
    """Seconds of the NumPy NARX baseline (best of 3)."""
    lags = 4
    K = len(y)
    cols = [y[lags - i : K - i] for i in range(1, lags + 1)]
    cols += [u[lags - i : K - i] for i in range(0, lags + 1)]
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        Z = np.column_stack(cols)
        Phi = MonomialLibrary((0, 1, 2, 3)).build(Z.shape[1]).transform(Z)
        np.linalg.lstsq(Phi, y[lags:], rcond=None)
        best = min(best, time.perf_counter() - t0)
    return best


def shares(model: TaylorIOModel, t_fit: float) -> list[tuple[str, float]]:
    """Where the fit's seconds went: the start (order search included), each candidate,
    pruning, and the rest (the floor, the standard errors, a short record's orders)."""
    d = model.diagnostics_
    parts = [("start (orders, block rows, the chosen order's refinements)",
              float(d["initialisation_seconds"]))]  # fmt: skip
    refined_at_start = set(d.get("order_refinement", {}).get(str(model.n_states_), {}))
    for name, cand in d["candidates"].items():
        if "pruned" in name:
            continue
        if name in refined_at_start:
            continue  # refined in the start, counted there
        parts.append((name, float(cand["seconds"])))
    parts.append(("pruning", float(d.get("pruning", {}).get("seconds", 0.0))))
    parts.append(("the rest", t_fit - sum(v for _, v in parts)))
    return parts


def measure(name: str, folder: Path, t_narx_of: Any) -> tuple:
    """The whole automatic fit of benchmark ``name`` against the NumPy NARX on its record."""
    bench = load_benchmark(name, folder)
    u = np.concatenate([r.u[:, 0] for r in bench.train])
    y = np.concatenate([r.y[:, 0] if r.y.ndim > 1 else r.y for r in bench.train])
    t_narx = t_narx_of(u, y)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        model = TaylorIOModel(degrees=(1, 2, 3), **SHARED).fit(
            [r.u for r in bench.train], [r.y for r in bench.train], dt=bench.ts
        )
        t_fit = time.perf_counter() - t0
    chosen = model.diagnostics_["selection"]["chosen"]
    print(f"\n{name}: samples {len(y)}, order chosen {model.n_states_}, parameters "
          f"{model.form_.n_params}, chosen {chosen!r}")  # fmt: skip
    print(f"NumPy NARX lstsq (220 columns), best of 3: {t_narx:.2f} s")
    print(f"TaylorIOModel fit: {t_fit:.1f} s = {t_fit / t_narx:.1f} x the NARX lstsq")
    print(f"{'part of the fit':>60}  seconds   share")
    for part, sec in shares(model, t_fit):
        print(f"{part[:60]:>60} {sec:8.1f} {sec / t_fit:7.1%}")
    race = model.diagnostics_["selection"].get("race", {})
    stopped = {k: v["stopped"] for k, v in race.items() if v.get("stopped")}
    print(f"stopped by the race: {stopped or 'none'}")
    return model, u, y, t_narx, bench


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "silverbox"
    ap.add_argument("--data", default=str(default), help="the Silverbox folder")
    ap.add_argument(
        "--state-only", action="store_true", help="skip the lagged form's two fits (7 min)"
    )
    ap.add_argument("--bouc-wen", default=str(default.parent / "bouc_wen"), help="its folder")
    ap.add_argument(
        "--wiener-hammerstein",
        default=str(default.parent / "wiener_hammerstein_2009"),
        help="the Wiener-Hammerstein 2009 folder (its fit takes about 4 minutes)",
    )
    ap.add_argument("--skip-wh", action="store_true", help="leave Wiener-Hammerstein out")
    args = ap.parse_args()
    folder = Path(args.data)
    if not folder.is_dir():
        print(f"skipped: no Silverbox data at {folder} (give --data)")
        return
    print(f"OPENBLAS_THREAD_TIMEOUT={os.environ.get('OPENBLAS_THREAD_TIMEOUT', 'unset')}, "
          f"kernel: {active_kernel()}")  # fmt: skip
    model, u, y, t_narx, bench = measure("silverbox", folder, narx_fit)
    d = model.diagnostics_
    print(f"{'candidate':>26}  stage  window  windows  iterations  jacobians  s/iteration  seconds")
    for name, cand in d["candidates"].items():
        for i, st in enumerate(cand["stages"]):
            print(
                f"{name[:26]:>26} {i:>6} {st['window']:>7} {st['windows']:>8} "
                f"{st['iterations']:>11} {st.get('jacobians', '-')!s:>10} "
                f"{st['seconds_per_iteration'] or 0:>12.3f} "
                + (f"{cand['seconds']:>8.1f}" if i == 0 else "")
            )
    # the cost of one Jacobian against one simulation, on the long stage's windows
    Us, Ys = model._scale_u(u[:, None]), model._scale_y(y[:, None])
    X = np.zeros((len(y), model.n_states_))
    win = make_windows([Record(u=Us, y=Ys, x=X)], model.diagnostics_["stages"][-1]["window"], 0)
    reps = []
    for jac in (False, True):
        t0 = time.perf_counter()
        _, dy, _ = simulate_windows(model.form_, model.theta_, win.x0, win.u, sensitivities=jac)
        reps.append(time.perf_counter() - t0)
    J = dy.reshape(-1, dy.shape[-1])
    t0 = time.perf_counter()
    residual_sums(np.zeros(len(J)), J)  # the Gauss-Newton sums LM forms from it
    gram = time.perf_counter() - t0
    print(
        f"one simulation of {len(win.x0)} windows {reps[0]:.3f} s; with the Jacobian "
        f"{reps[1]:.3f} s = {reps[1] / reps[0]:.1f} x; its Gram product J'J "
        f"({J.shape[0]} x {J.shape[1]}) {gram:.3f} s"
    )
    # what the selection costs: the same fit with the order given and two candidates
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        two = TaylorIOModel(
            degrees=(1, 2, 3), **{**SHARED, "n_states": model.n_states_},
            branches=None, hysteresis=False, prune=False,
        ).fit(u, y, dt=bench.ts)  # fmt: skip
        t_two = time.perf_counter() - t0
    print(f"the order given ({model.n_states_}), the linear and cubic candidates only (no "
          f"branches, hysteresis, pruning): {t_two:.1f} s = {t_two / t_narx:.1f} x the NARX "
          f"lstsq; chosen {two.diagnostics_['selection']['chosen']!r}")  # fmt: skip
    wh = Path(args.wiener_hammerstein)
    if not args.skip_wh:
        if wh.is_dir():
            measure("wiener_hammerstein_2009", wh, narx_fit)
        else:
            print(f"Wiener-Hammerstein skipped: no data at {wh} (give --wiener-hammerstein)")
    bouc_wen(Path(args.bouc_wen))
    if not args.state_only:
        lagged(u, y, bench, t_narx)


def bouc_wen(folder: Path) -> None:
    """Bouc-Wen's whole fit, timed by `run_benchmark` (what `taylorid benchmark bouc_wen`
    runs)."""
    if not folder.is_dir():
        print(f"Bouc-Wen skipped: no data at {folder} (give --bouc-wen)")
        return
    info = run_benchmark("bouc_wen", folder).info
    print(f"Bouc-Wen whole fit (chosen {info['chosen']!r}): {info['fit_seconds']:.1f} s, "
          "target 40 s")  # fmt: skip


def lagged(u: np.ndarray, y: np.ndarray, bench: object, t_narx: float) -> None:
    """The lagged form on the NARX's regressors, with each kernel, against the NARX."""
    times, chosen = {}, {}
    for kernel in ("numba", "numpy") if active_kernel() == "numba" else ("numpy",):
        with warnings.catch_warnings(), use_kernel(kernel):
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            model = TaylorIOModel(structure="lagged", lags=(4, 5), degrees=(1, 2, 3))
            model.fit(u, y, dt=bench.ts)
            times[kernel] = time.perf_counter() - t0
        sel = model.diagnostics_["selection"]
        chosen[kernel] = f"{sel['chosen']} (held-out {sel['held_out_mse'][sel['chosen']]:.4g})"
    for kernel, t in times.items():
        print(f"lagged form, {kernel} kernel: {t:.1f} s = {t / t_narx:.1f} x the NARX lstsq; "
              f"chosen {chosen[kernel]}")  # fmt: skip
    if len(times) == 2:
        print(f"compiled lagged kernel: {times['numpy'] / times['numba']:.1f} x the NumPy path")


if __name__ == "__main__":
    main()
