"""What each part of an input-output fit costs as the record grows, and the exponent.

A Duffing-like map (2 states, a cubic, a Gaussian input), the whole automatic fit with
the benchmarks' settings at each length of ``--samples`` (default 1e4 and 1e5; 1e6 takes
about 15 minutes here). For each part of the fit (the start: the order search with the
chosen order's refinements; each later candidate; pruning; the rest) it prints the
seconds, then the exponent ``b`` of ``seconds ~ samples^b`` between consecutive lengths,
the NumPy NARX ``lstsq`` of `io_fit.py` on the same record beside it.

    python benchmarks/io_stages.py [--samples 1e4,1e5,1e6]
"""

from __future__ import annotations

import argparse
import math
import time
import warnings

import numpy as np
from io_fit import narx_fit, shares

from taylorid import TaylorIOModel
from taylorid.studies.benchmarks import SHARED


def record(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` samples of the Duffing-like map under a Gaussian input, 1 % output noise."""
    rng = np.random.default_rng(0)
    u = 0.3 * rng.normal(size=n)
    x, y = np.zeros(2), np.empty(n)
    for k in range(n):
        y[k] = x[0]
        x = np.array([0.8 * x[0] + 0.3 * x[1], -0.3 * x[0] + 0.8 * x[1] + u[k] - 0.2 * x[0] ** 3])
    return u, y + 0.01 * y.std() * rng.normal(size=n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", default="1e4,1e5", help="record lengths, comma-separated")
    sizes = [int(float(v)) for v in ap.parse_args().samples.split(",")]
    table: dict[int, dict[str, float]] = {}
    for n in sizes:
        u, y = record(n)
        t_narx = narx_fit(u, y)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            model = TaylorIOModel(**SHARED).fit(u, y)
            t_fit = time.perf_counter() - t0
        parts = dict(shares(model, t_fit))
        parts = {("start" if k.startswith("start") else k): v for k, v in parts.items()}
        table[n] = {**parts, "whole fit": t_fit, "NumPy NARX lstsq": t_narx}
        chosen = model.diagnostics_["selection"]["chosen"]
        print(f"{n} samples: {t_fit:.1f} s = {t_fit / t_narx:.1f} x the NARX; chosen {chosen!r}")
    names = list(dict.fromkeys(k for row in table.values() for k in row))
    print(f"\n{'part':>44} " + " ".join(f"{n:>10}" for n in sizes) + "   exponent(s)")
    for name in names:
        row = [table[n].get(name) for n in sizes]
        cells = " ".join(f"{v:>10.2f}" if v is not None else f"{'-':>10}" for v in row)
        exps = []
        for i in range(len(sizes) - 1):
            v0, v1 = row[i], row[i + 1]
            if v0 and v1 and v0 > 0 and v1 > 0:
                exps.append(f"{math.log(v1 / v0) / math.log(sizes[i + 1] / sizes[i]):.2f}")
        print(f"{name[:44]:>44} {cells}   {', '.join(exps) or '-'}")


if __name__ == "__main__":
    main()
