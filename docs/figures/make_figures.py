"""The guide pages' figures: ``python docs/figures/make_figures.py`` writes them here.

Each figure is computed by taylorid now, except ``scale.png`` (the benchmark table
the scale guide quotes, measured by ``make bench``) and the ``benchmark_*.png`` of
the real-data page, which ``taylorid benchmark NAME --data ../shared/data/NAME
--out docs/figures`` writes (they need the benchmark data). ``report_*.png`` are
screenshots of input-output reports in headless Chromium (needs ``playwright``
and Debian's ``chromium``; Silverbox's needs its data), ``getting_started.png``
one of the built page (after ``make docs``).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import taylorid as ti
from taylorid.studies.systems import Duffing

HERE = Path(__file__).resolve().parent


def save(fig, name: str) -> None:
    fig.savefig(HERE / name, dpi=90)
    plt.close(fig)
    print("wrote", name)


def noisy_logs() -> None:
    """Coefficient error of the Duffing fit against the noise level, per derivative estimator."""
    t = np.linspace(0, 40, 8001)
    u = 0.8 * np.sin(0.7 * t) + 0.5 * np.sin(2.3 * t)
    data = Duffing().simulate(t, u, x0=[0.5, 0.0])
    true = ti.TaylorModel(degrees=(1, 3)).fit(data.x, data.u, x_dot=data.x_dot).coef_
    levels = [1e-4, 3e-4, 1e-3, 3e-3, 1e-2]
    rng = np.random.default_rng(0)
    variants = {
        "central differences": {"differentiation": "fd"},
        "Savitzky-Golay": {"differentiation": "savgol"},
        "smoothing spline (GCV)": {"differentiation": "spline"},
        "integral (weak) form": {"formulation": "integral", "window": 40},
    }
    fig, ax = plt.subplots(figsize=(7, 3.4))
    for label, params in variants.items():
        errs = []
        for s in levels:
            x = data.x + s * rng.standard_normal(data.x.shape)
            coef = ti.TaylorModel(degrees=(1, 3), **params).fit(x, data.u, t=t).coef_
            errs.append(np.abs(coef - true).max())
        ax.loglog(levels, errs, "o-", label=label)
    ax.set_xlabel("measurement noise (std of x)")
    ax.set_ylabel("largest coefficient error")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save(fig, "noisy_logs.png")


def numerics() -> None:
    """Condition of the basis with and without column scaling, against the degree."""
    rng = np.random.default_rng(1)
    z = rng.uniform(-1, 1, size=(5000, 4)) * np.array([1.0, 10.0, 0.1, 100.0])
    degs = [1, 2, 3, 4, 5]
    raw, scaled = [], []
    for d in degs:
        theta = ti.MonomialLibrary(tuple(range(1, d + 1))).build(4).transform(z)
        raw.append(np.linalg.cond(theta))
        s = np.sqrt(np.mean(theta**2, axis=0))
        scaled.append(np.linalg.cond(theta / s))
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.semilogy(degs, raw, "o-", label="basis as evaluated")
    ax.semilogy(degs, scaled, "s-", label="columns scaled to unit RMS")
    ax.set_xlabel("highest degree (all degrees from 1)")
    ax.set_ylabel("condition number")
    ax.set_xticks(degs)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save(fig, "numerics.png")


def layout() -> None:
    """The layers of the package, lowest at the bottom."""
    sys.path.insert(0, str(HERE.parents[1] / "tests"))
    from test_architecture import LAYERS

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for i, layer in enumerate(LAYERS):
        names = sorted(layer)
        for j, nm in enumerate(names):
            w = 1.0 / len(names)
            ax.add_patch(plt.Rectangle((j * w + 0.01, i + 0.08), w - 0.02, 0.84, color="#cde"))
            ax.text(j * w + w / 2, i + 0.5, nm, ha="center", va="center", fontsize=9)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, len(LAYERS))
    ax.set_yticks(np.arange(len(LAYERS)) + 0.5, [str(i) for i in range(len(LAYERS))])
    ax.set_ylabel("layer (imports only go down)")
    ax.set_xticks([])
    fig.tight_layout()
    save(fig, "layout.png")


def model_files() -> None:
    """A saved model read back gives the same simulation, bit for bit."""
    t = np.linspace(0, 20, 4001)
    u = 0.8 * np.sin(0.7 * t)
    data = Duffing().simulate(t, u, x0=[0.5, 0.0])
    model = ti.TaylorModel(degrees=(1, 3)).fit(data.x, data.u, t=t)
    path = Path(tempfile.mkdtemp()) / "m.json"
    ti.save_model(model, path)
    back = ti.load_model(path)
    a = model.simulate(data.u, t=t, x0=data.x[0])
    b = back.simulate(data.u, t=t, x0=data.x[0])
    fig, axes = plt.subplots(1, 2, figsize=(9, 3))
    axes[0].plot(t, a.x[:, 0], "k", label="fitted model")
    axes[0].plot(t, b.x[:, 0], "r--", label=f"read back from {path.name}")
    axes[0].legend(fontsize=8)
    axes[0].set_xlabel("t [s]")
    axes[1].plot(t, a.x[:, 0] - b.x[:, 0], "b")
    axes[1].set_title("difference (exactly zero: floats stored round-trip)", fontsize=9)
    axes[1].set_xlabel("t [s]")
    fig.tight_layout()
    save(fig, "model_files.png")


def scale() -> None:
    """Fit time over the BLAS floor, from the benchmark table the scale guide quotes."""
    sizes = ["1e4", "1e5", "1e6", "1e7"]
    rows = {  # `make bench`, x floor column (docs/guide/scale.md)
        "taylorid": [1.20, 1.08, 0.93, 1.03],
        "dask (threads)": [1.48, 1.06, 0.88, 0.97],
        "dask cluster (2 workers)": [3.56, 1.28, 1.02, 0.66],
        "numpy lstsq": [3.62, 4.49, 8.35, np.nan],
    }
    fig, ax = plt.subplots(figsize=(7, 3.2))
    w = 0.2
    for i, (label, v) in enumerate(rows.items()):
        ax.bar(np.arange(4) + (i - 1.5) * w, v, w, label=label)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xticks(np.arange(4), sizes)
    ax.set_xlabel("samples (6 variables, degrees 1 and 3)")
    ax.set_ylabel("time / BLAS floor")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save(fig, "scale.png")


def _shots(page: Path, prefix: str, sections: bool = True) -> None:
    """Screenshots of an HTML report: its top and, with ``sections``, its linearisation."""
    from playwright.sync_api import sync_playwright

    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=browser, args=["--no-sandbox"])
        p = b.new_page(viewport={"width": 1100, "height": 1400})
        p.goto(page.as_uri())
        p.wait_for_load_state("load")
        p.screenshot(path=str(HERE / f"{prefix}_top.png" if sections else HERE / f"{prefix}.png"))
        if sections:
            where = "[...document.querySelectorAll('h2')].find(h => h.textContent.startsWith('{}'))"
            top, end = (
                p.evaluate(where.format(h) + ".getBoundingClientRect().top + window.scrollY")
                for h in ("Linearisation", "Candidates")
            )
            clip = {"x": 0, "y": top - 10, "width": 1100, "height": end - top}
            p.screenshot(path=str(HERE / f"{prefix}_linear.png"), full_page=True, clip=clip)
        b.close()
    print("wrote", prefix)


def report() -> None:
    """Screenshots of the report of the getting-started page's record."""
    page = Path(tempfile.mkdtemp()) / "report.html"
    guide = (HERE.parent / "guide" / "getting-started.md").read_text()
    import re

    code = re.findall(r"```python\n(.*?)```", guide, flags=re.S)
    namespace: dict = {}
    for block in code[:2]:  # the record and the fit
        exec(block, namespace)
    ti.report(namespace["model"], namespace["test"], page, title="taylorid report")
    _shots(page, "report")


def report_silverbox(folder: str = "../shared/data/silverbox") -> None:
    """A screenshot of the chosen model's report on Silverbox's multisine test."""
    from taylorid.studies.benchmarks import SHARED
    from taylorid.studies.datasets import load_benchmark

    bench = load_benchmark("silverbox", folder)
    model = ti.TaylorIOModel(**SHARED).fit(
        [r.u for r in bench.train], [r.y for r in bench.train], dt=bench.ts
    )
    rec = bench.tests["multisine"]
    page = Path(tempfile.mkdtemp()) / "silverbox.html"
    ti.report(model, (rec.u, rec.y), page, init_window=50, title="taylorid on silverbox: multisine")
    _shots(page, "report_silverbox", sections=False)


def getting_started(html: str = "docs/_build/html") -> None:
    """A screenshot of the built getting-started page (``make docs`` first)."""
    _shots(Path(html).resolve() / "guide" / "getting-started.html", "getting_started", False)


if __name__ == "__main__":
    for job in (noisy_logs, numerics, layout, model_files, scale, report):
        job()
    if Path("../shared/data/silverbox").is_dir():
        report_silverbox()
    if Path("docs/_build/html").is_dir():
        getting_started()
