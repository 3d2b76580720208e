"""Benchmarks: basis evaluation; fit time and peak memory against NumPy, the floor and PySINDy.

Run with ``make bench`` (or ``python benchmarks/run.py [--sizes 1e4,1e5,1e6,1e7]``).
Every fit is measured in a fresh subprocess, so its peak RSS is its own (fits of
at most 1e6 samples are timed as the best of several calls there: 30 at 1e4,
where a call is a few milliseconds and one preempted call says nothing, 10 at
1e5, 3 at 1e6; 1e7 as one call after a warm-up fit on its first two blocks, so
a one-time warm-up of the process does not count as the fit's cost); the
figure reported is the peak RSS *beyond* the input data (RSS after the data
are in memory is subtracted). Ratios are against baselines measured in the
same run: the "floor" is building the basis block by block plus its Gram
product (BLAS syrk), the least any normal-equation method can do; NumPy
``lstsq`` on the materialised basis is the plain approach. "x floor" divides a
method's time by the floor timed in the method's own process, one floor call
after each of its calls (best of as many), so both see the same machine load
on a shared machine ("floor s" is that floor; the floor's own row is its own
process).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

P, DEGREES, N_TARGETS = 6, (1, 3), 5
CHUNK = 65_536


def _status_mb(key: str) -> float | None:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def _reset_peak() -> float:
    """Reset the peak-RSS mark (Linux clear_refs) and return the current RSS in MB."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass
    cur = _status_mb("VmRSS")
    return peak_rss_mb() if cur is None else cur


def peak_rss_mb() -> float:
    """Peak RSS of this process in MB (VmHWM: unlike ru_maxrss it is not inherited over exec)."""
    peak = _status_mb("VmHWM")
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0 if peak is None else peak


def _make_data(n: int, folder: Path | None = None):
    from taylorid import MonomialLibrary

    rng = np.random.default_rng(0)
    z = rng.uniform(-1, 1, (n, P))
    lib = MonomialLibrary(DEGREES).fit(z[:1])
    coef = rng.standard_normal((N_TARGETS, lib.n_output_features_))
    xd = np.empty((n, N_TARGETS))
    for s in range(0, n, CHUNK):
        xd[s : s + CHUNK] = lib.transform(z[s : s + CHUNK]) @ coef.T
    xd += 1e-3 * rng.standard_normal(xd.shape)
    x, u = np.ascontiguousarray(z[:, :5]), np.ascontiguousarray(z[:, 5:])
    return x, u, xd


def _rss_anon_mb() -> float:
    """Anonymous resident memory in MB: RSS less the (reclaimable) pages of mapped files."""
    v = _status_mb("RssAnon")
    return peak_rss_mb() if v is None else v


def _selection(n: int, mapped: bool) -> dict:
    """``d_optimal`` on ``n`` candidates of the 62-term basis against one QR of it.

    The baseline is one Householder QR (LAPACK ``geqrf``, R only) of the same
    matrix in memory; the reference determinant is the greedy start (the first
    L pivots of a column-pivoted QR of the scaled matrix's transpose). Both are
    timed as the best of two runs. With ``mapped``, ``d_optimal`` reads the
    candidates from a memory map, and the anonymous memory it adds (sampled
    every 5 ms; the map's own file pages are reclaimable and not counted) is
    its working set.
    """
    import threading

    import scipy.linalg as sla

    import taylorid as ti
    from taylorid.design.sampling import d_optimal, log10_abs_det

    rng = np.random.default_rng(0)
    lib = ti.MonomialLibrary(DEGREES).build(P)
    folder = Path(tempfile.mkdtemp())
    theta = np.lib.format.open_memmap(folder / "theta.npy", "w+", np.float64, (n, 62))
    for s in range(0, n, CHUNK):
        theta[s : s + CHUNK] = lib.transform(rng.standard_normal((min(CHUNK, n - s), P)))
    theta.flush()
    del theta
    mm = np.load(folder / "theta.npy", mmap_mode="r")
    dense = None if mapped else np.array(mm)
    source = mm if mapped else dense
    base = _rss_anon_mb()
    peak = [base]
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            peak[0] = max(peak[0], _rss_anon_mb())
            done.wait(0.005)

    th = threading.Thread(target=sample)
    th.start()
    seconds = np.inf
    for _ in range(2):
        t0 = time.perf_counter()
        idx = d_optimal(source)
        seconds = min(seconds, time.perf_counter() - t0)
    done.set()
    th.join()
    dense = np.array(mm) if dense is None else dense
    qr = np.inf
    for _ in range(2):
        t0 = time.perf_counter()
        sla.qr(dense, mode="r", check_finite=False)
        qr = min(qr, time.perf_counter() - t0)
    scaled = dense / np.linalg.norm(dense, axis=0)
    piv = sla.qr(scaled.T, mode="r", pivoting=True, check_finite=False)[1][:62]
    return {
        "method": "d_optimal",
        "n": n,
        "mapped": mapped,
        "seconds": seconds,
        "qr_seconds": qr,
        "ratio_to_qr": seconds / qr,
        "log10_abs_det": log10_abs_det(dense, idx),
        "log10_abs_det_greedy": log10_abs_det(dense, np.sort(piv)),
        "peak_extra_mb": peak[0] - base if mapped else float("nan"),
    }


def _fit_once(method: str, x, u, xd, n: int):
    """One fit by ``method``; the coefficients (None for the floor and PySINDy)."""
    from scipy.linalg.blas import dsyrk

    import taylorid as ti

    coef = None
    if method == "floor":
        lib = ti.MonomialLibrary(DEGREES).fit(np.zeros((1, P)))
        L = lib.n_output_features_
        G = np.zeros((L + N_TARGETS, L + N_TARGETS), order="F")
        M = np.empty((CHUNK, L + N_TARGETS))
        for s in range(0, n, CHUNK):
            b = min(CHUNK, n - s)
            lib.transform(np.hstack([x[s : s + b], u[s : s + b]]), out=M[:b, :L])
            M[:b, L:] = xd[s : s + b]
            G = dsyrk(1.0, M[:b].T, beta=1.0, c=G, trans=0, overwrite_c=1)
    elif method in ("taylorid", "stream-memmap"):
        m = ti.TaylorModel(degrees=DEGREES).fit(x, u, x_dot=xd)
        coef = m.coef_
    elif method == "dask":
        m = ti.TaylorModel(degrees=DEGREES).fit(x, u, x_dot=xd)
        coef = m.coef_
    elif method == "numpy-lstsq":
        theta = ti.MonomialLibrary(DEGREES).fit_transform(np.hstack([x, u]))
        coef = np.linalg.lstsq(theta, xd, rcond=None)[0].T
    elif method == "pysindy":
        import pysindy as ps

        model = ps.SINDy(
            feature_library=ps.PolynomialLibrary(degree=3, include_bias=False),
            optimizer=ps.STLSQ(threshold=0.0, alpha=0.0),
        )
        model.fit(x, u=u, x_dot=xd, t=1.0)
    else:
        raise SystemExit(f"unknown method {method}")
    return coef


def _one(method: str, n: int, ref_file: str | None) -> dict:

    if method in ("d_optimal", "d_optimal-mapped"):
        return _selection(n, mapped=method == "d_optimal-mapped")

    if method == "stream-memmap":
        folder = Path(tempfile.mkdtemp())
        x, u, xd = _make_data(n)
        for name, a in (("x", x), ("u", u), ("xd", xd)):
            np.save(folder / f"{name}.npy", a)
        del x, u, xd
        x, u, xd = (np.load(folder / f"{k}.npy", mmap_mode="r") for k in ("x", "u", "xd"))
    else:
        x, u, xd = _make_data(n)
    raw = x, u, xd  # NumPy (or memory-mapped) arrays, for the paired floor

    def floor() -> None:
        _fit_once("floor", *raw, n)

    if method == "dask":  # the arrays exist before the fit: what is measured is the fit's own
        import dask.array as da

        chunks = max(CHUNK, n // 64)
        x, u, xd = (da.from_array(a, chunks=(chunks, -1)) for a in (x, u, xd))
    if method in ("dask-cluster", "cluster-coloc"):
        coef, seconds, extra, floor_s = _dask_cluster(
            x, u, xd, floor, colocated=method == "cluster-coloc"
        )
        return _report(method, n, seconds, extra, coef, ref_file, floor_s)
    # Fits are timed as the best of 30 calls at 1e4, 10 at 1e5, 3 at 1e6 (`_repeats`), the
    # first one included in the memory figure: what a call costs, not the process's warm-up.
    # The memory figure is the peak over every call, warm-up included, beyond `base`.
    repeats = _repeats(method, n)
    base = _reset_peak()
    if repeats == 1 and method != "pysindy":
        # One large call: a warm-up fit on the first two blocks first (imports, thread
        # pools, first BLAS calls), as the cluster's workers get; its memory still counts.
        w = min(n, 2 * CHUNK)
        _fit_once(method, x[:w], u[:w], xd[:w], w)
    paired = method not in ("floor", "pysindy")
    seconds = floor_s = np.inf
    for rep in range(repeats):
        t0 = time.perf_counter()
        coef = _fit_once(method, x, u, xd, n)
        seconds = min(seconds, time.perf_counter() - t0)
        if rep == 0:  # before any floor call: the method's own memory
            extra = max(peak_rss_mb() - base, 0.0)
        if paired:  # the floor in the same process, call for call: the same machine load
            t0 = time.perf_counter()
            floor()
            floor_s = min(floor_s, time.perf_counter() - t0)
    out = _report(method, n, seconds, extra, coef, ref_file, floor_s if paired else None)
    if method == "numpy-lstsq" and ref_file:
        np.save(ref_file, coef)
    return out


def _repeats(method: str, n: int) -> int:
    """Calls timed (the best is reported): more where one call is short and noise is large."""
    if method == "pysindy" or n > 1_000_000:
        return 1
    return 30 if n <= 10_000 else 10 if n <= 100_000 else 3


def _best_of(k: int, fn):
    """The least time of ``k`` calls of ``fn()``, and the last call's result."""
    best, out = np.inf, None
    for _ in range(k):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _report(
    method: str, n: int, seconds: float, extra_mb: float, coef, ref_file, floor_s=None
) -> dict:
    out = {"method": method, "n": n, "seconds": seconds, "peak_extra_mb": extra_mb}
    if floor_s is not None:
        out["paired_floor_seconds"] = floor_s
    if coef is not None and ref_file and os.path.exists(ref_file):
        ref = np.load(ref_file)
        out["rel_diff_vs_lstsq"] = float(np.max(np.abs(coef - ref)) / np.max(np.abs(ref)))
    return out


def _dask_cluster(x, u, xd, floor, colocated=False):
    """A two-worker ``LocalCluster`` (processes, one thread each), the data already on it.

    The three arrays are persisted apart, so the state and derivative chunks of
    one task are often on different workers and one of them is copied; with
    ``colocated`` they are persisted as one array (as the columns of one
    dataframe are) and a task's columns are views of one chunk.

    One fit on the first two chunks warms the workers up (imports, first BLAS calls)
    before the clock starts, as on a cluster that is already running.

    The time is the fit alone (the best of `_repeats` fits); the memory is the
    largest rise of a worker's RSS during the fits over its RSS with the data in
    place (sampled every 10 ms), summed over the workers: what a fit holds in flight.
    """
    import threading

    import dask.array as da
    import psutil
    from distributed import Client, LocalCluster, wait

    import taylorid as ti

    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        chunks = max(CHUNK, len(x) // 64)
        if colocated:
            whole = client.persist(da.from_array(np.hstack([x, u, xd]), chunks=(chunks, -1)))
            wait(whole)
            nx, nu = x.shape[1], u.shape[1]
            arrs = [whole[:, :nx], whole[:, nx : nx + nu], whole[:, nx + nu :]]
        else:
            arrs = [client.persist(da.from_array(a, chunks=(chunks, -1))) for a in (x, u, xd)]
            wait(arrs)
        # A running cluster has imported the package and warmed its workers up: one fit
        # on the first two chunks does that before the clock starts.
        warm = [a[: 2 * chunks] for a in arrs]
        ti.TaylorModel(degrees=DEGREES).fit(warm[0], warm[1], x_dot=warm[2])
        pids = list(client.run(os.getpid).values())
        procs = [psutil.Process(p) for p in pids]
        base = [p.memory_info().rss for p in procs]
        peak = list(base)
        done = threading.Event()

        def sample():
            while not done.is_set():
                for i, p in enumerate(procs):
                    peak[i] = max(peak[i], p.memory_info().rss)
                done.wait(0.01)

        th = threading.Thread(target=sample)
        th.start()
        k = _repeats("dask-cluster", len(x))
        seconds, m = _best_of(
            k, lambda: ti.TaylorModel(degrees=DEGREES).fit(*arrs[:2], x_dot=arrs[2])
        )
        done.set()
        th.join()
        extra = sum(pk - b for pk, b in zip(peak, base, strict=True)) / 2**20
        floor_s, _ = _best_of(k, floor)  # the floor, workers idle
        return m.coef_, seconds, extra, floor_s


def _run_sub(method: str, n: int, ref_file: str, timeout: float) -> dict:
    cmd = [sys.executable, __file__, "--one", method, str(n), ref_file]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"method": method, "n": n, "skipped": f"over {timeout:.0f} s"}
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["failed"])[-1]
        return {"method": method, "n": n, "skipped": last[:80]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _have(*modules: str) -> bool:
    import importlib.util

    return all(importlib.util.find_spec(m) is not None for m in modules)


def basis_speed(n: int = 1_000_000) -> dict:
    """The basis into a preallocated output, each kernel, against one NumPy multiply of the
    output's size (two full arrays read, one written), best of 5 each, interleaved."""
    import taylorid as ti
    from taylorid.utils._kernel_choice import use_kernel

    rng = np.random.default_rng(0)
    z = rng.uniform(-1, 1, (n, P))
    lib = ti.MonomialLibrary(DEGREES).fit(z[:1])
    L = lib.n_output_features_
    out = np.empty((n, L))
    a, b = rng.standard_normal((n, L)), rng.standard_normal((n, L))
    kernels = ["numpy"] + (["numba"] if _have("numba") else [])
    best = dict.fromkeys([*kernels, "multiply"], np.inf)
    with use_kernel(kernels[-1]):
        lib.transform(z[:1000], out=out[:1000])  # compiled before the clock
    for _ in range(5):
        for k in kernels:
            with use_kernel(k):
                t0 = time.perf_counter()
                lib.transform(z, out=out)
                best[k] = min(best[k], time.perf_counter() - t0)
        t0 = time.perf_counter()
        np.multiply(a, b, out=out)
        best["multiply"] = min(best["multiply"], time.perf_counter() - t0)
    gb = n * L * 8 / 1e9
    fastest = min(best[k] for k in kernels)
    return {
        "n": n,
        "L": L,
        "basis_s": fastest,
        "basis_samples_per_s": n / fastest,
        "basis_gb_per_s": gb / fastest,
        "multiply_s": best["multiply"],
        "multiply_gb_per_s": gb / best["multiply"],
        "ratio_basis_over_multiply": fastest / best["multiply"],
        "ratio_by_kernel": {k: best[k] / best["multiply"] for k in kernels},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", default="1e4,1e5,1e6,1e7")
    ap.add_argument("--one", nargs=3, metavar=("METHOD", "N", "REF"), help=argparse.SUPPRESS)
    ap.add_argument("--json", action="store_true", help="Print the results as JSON too.")
    args = ap.parse_args()
    if args.one:
        print(json.dumps(_one(args.one[0], int(args.one[1]), args.one[2])))
        return
    sizes = [int(float(s)) for s in args.sizes.split(",")]
    try:
        import pysindy  # noqa: F401

        have_sindy = True
    except ImportError:
        have_sindy = False
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, "
        f"NumPy {np.__version__}"
    )
    selection: list[dict] = []
    bs = basis_speed()
    print(
        f"\nbasis evaluation, 6 variables, degrees (1, 3), L = {bs['L']}, N = {bs['n']:.0e}: "
        f"{bs['basis_s']:.3f} s = {bs['basis_samples_per_s'] / 1e6:.1f} M samples/s, "
        f"{bs['basis_gb_per_s']:.2f} GB/s written; NumPy multiply of the same output size "
        f"{bs['multiply_s']:.3f} s ({bs['multiply_gb_per_s']:.2f} GB/s); "
        f"ratio basis/multiply = {bs['ratio_basis_over_multiply']:.2f} ("
        + ", ".join(f"{k} {v:.2f}" for k, v in bs["ratio_by_kernel"].items())
        + "; target <= 1.5)"
    )
    print("\nd_optimal on N candidates of the 62-term basis (in memory; 1e6 as a memory map):")
    print(
        f"{'N':>9} {'seconds':>8} {'QR s':>7} {'x QR':>6} {'log10|det|':>11} {'greedy':>8} "
        f"{'extra MB':>9}"
    )
    for n_sel, kind in ((100_000, "d_optimal"), (1_000_000, "d_optimal-mapped")):
        r = _run_sub(kind, n_sel, "", timeout=600)
        if "skipped" in r:
            print(f"{n_sel:>9.0e} skipped: {r['skipped']}")
            continue
        extra = "" if not r["mapped"] else f"{r['peak_extra_mb']:9.0f}"
        print(
            f"{n_sel:>9.0e} {r['seconds']:8.3f} {r['qr_seconds']:7.3f} {r['ratio_to_qr']:6.2f} "
            f"{r['log10_abs_det']:11.2f} {r['log10_abs_det_greedy']:8.2f} {extra:>9}"
        )
        selection.append(r)
    methods = ["floor", "taylorid", "stream-memmap", "dask", "dask-cluster", "cluster-coloc"]
    methods += ["numpy-lstsq"] + (["pysindy"] if have_sindy else [])
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            ref = os.path.join(tmp, f"ref_{n}.npy")
            for method in ["numpy-lstsq"] + [m for m in methods if m != "numpy-lstsq"]:
                if method == "numpy-lstsq" and n > 2_000_000:
                    results.append(
                        {"method": method, "n": n, "skipped": "materialised basis > 5 GB"}
                    )
                    continue
                if method == "pysindy" and n > 1_000_000:
                    results.append({"method": method, "n": n, "skipped": "about 10 min and 33 GB"})
                    continue
                if "cluster" in method and not _have("distributed", "psutil"):
                    results.append({"method": method, "n": n, "skipped": "needs distributed"})
                    continue
                results.append(_run_sub(method, n, ref, timeout=240))
    print(
        "\nfit: 6 variables, degrees (1, 3), 5 targets; seconds, peak RSS beyond the input, ratios"
    )
    head = (
        f"{'N':>9} {'method':<14} {'seconds':>9} {'floor s':>8} {'extra MB':>9} {'x floor':>8} "
        f"{'lstsq/this':>10} {'sindy/this':>10} {'vs lstsq':>9}"
    )
    print(head)
    by = {(r["method"], r["n"]): r for r in results}
    for n in sizes:
        floor = by.get(("floor", n), {}).get("seconds")
        lst = by.get(("numpy-lstsq", n), {}).get("seconds")
        sindy = by.get(("pysindy", n), {}).get("seconds")
        for method in methods:
            r = by.get((method, n))
            if r is None:
                continue
            if "skipped" in r:
                print(f"{n:>9.0e} {method:<14} skipped: {r['skipped']}")
                continue
            s = r["seconds"]
            own = r.get("paired_floor_seconds", floor)  # the floor timed in the same process
            fl = f"{s / own:8.2f}" if own else f"{'':>8}"
            fs = f"{own:8.3f}" if own else f"{'':>8}"
            ls = f"{lst / s:10.1f}" if lst else f"{'':>10}"
            sd = f"{sindy / s:10.1f}" if sindy else f"{'':>10}"
            acc = f"{r['rel_diff_vs_lstsq']:9.1e}" if "rel_diff_vs_lstsq" in r else f"{'':>9}"
            mb = r["peak_extra_mb"]
            print(f"{n:>9.0e} {method:<14} {s:9.3f} {fs} {mb:9.0f} {fl} {ls} {sd} {acc}")
    if not have_sindy:
        print("\n(PySINDy not installed: pip install 'taylorid[bench]' to include it)")
    print(
        "\nPySINDy uses PolynomialLibrary(degree=3): 83 columns "
        "(it cannot express degrees 1 and 3 only)."
    )
    if args.json:
        print(json.dumps({"basis": bs, "selection": selection, "fits": results}, indent=1))


if __name__ == "__main__":
    main()
