"""The first fit after an install against the second: what compiling the kernels costs a user.

Each case starts from an empty Numba cache (a fresh ``NUMBA_CACHE_DIR``, as a new install
has) and fits the same record twice in one new process, timing both:

- **no compile step**: the first fit compiles the kernels it calls;
- **after ``taylorid compile``** (what ``make`` runs after installing): the first fit
  loads them from the cache.

The record is Silverbox's estimation record (``--data``, default
``../shared/data/silverbox``) with the benchmark's settings, or, where that is absent, a
Duffing-like map of 20,000 samples (`io_stages.record`). The target: the first fit at
most 1.5 times the second.

    python benchmarks/first_fit.py [--data ...]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The child: fit the record twice, print both times as JSON.
CHILD = """
import json, sys, time, warnings
from taylorid import TaylorIOModel
from taylorid.studies.benchmarks import SHARED
folder = sys.argv[1]
if folder:
    from taylorid.studies.datasets import load_benchmark
    bench = load_benchmark("silverbox", folder)
    u, y, dt = [r.u for r in bench.train], [r.y for r in bench.train], bench.ts
else:
    sys.path.insert(0, sys.argv[2])
    from io_stages import record
    (u, y), dt = record(20_000), 1.0
times = []
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    for _ in range(2):
        t0 = time.perf_counter()
        TaylorIOModel(**SHARED).fit(u, y, dt=dt)
        times.append(time.perf_counter() - t0)
print(json.dumps(times))
"""


def case(folder: str, precompile: bool) -> tuple[float, float, float]:
    """(compile step's seconds, first fit's, second fit's), from an empty cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        t_compile = 0.0
        if precompile:
            t0 = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "taylorid.cli", "compile"], env=env, check=True,
                capture_output=True,
            )  # fmt: skip
            t_compile = time.perf_counter() - t0
        out = subprocess.run(
            [sys.executable, "-c", CHILD, folder, str(Path(__file__).resolve().parent)], env=env,
            check=True, capture_output=True, text=True,
        )  # fmt: skip
        first, second = json.loads(out.stdout.strip().splitlines()[-1])
        return t_compile, first, second


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "silverbox"
    ap.add_argument("--data", default=str(default), help="the Silverbox folder")
    folder = Path(ap.parse_args().data)
    name = "Silverbox" if folder.is_dir() else "a 20,000-sample Duffing-like map"
    arg = str(folder) if folder.is_dir() else ""
    print(f"the first fit after an install against the second, on {name} (target <= 1.5)")
    for label, pre in (("no compile step", False), ("after `taylorid compile`", True)):
        t_compile, first, second = case(arg, pre)
        step = f"compile step {t_compile:5.1f} s, " if pre else ""
        print(f"{label:>26}: {step}first fit {first:6.1f} s, second {second:6.1f} s: "
              f"{first / second:4.2f} x")  # fmt: skip


if __name__ == "__main__":
    main()
