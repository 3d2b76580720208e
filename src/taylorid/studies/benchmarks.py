"""Real benchmarks through the generic input-output path, with peers side by side.

Every benchmark is fitted by the same estimator with the same settings,
`TaylorIOModel` with ``SHARED`` below: latent states, the order chosen on
the held-out blocks of the estimation data (``n_states="auto"``), Taylor terms of
degrees 1, 2 and 3 in the state equation, a linear output equation. What a
recipe may change is only the degrees (documented per benchmark; none does
today), never anything chosen on a test set. The fit refines the linear model
too and returns whichever of the two has the lower error on the held-out blocks
of the estimation data: that model is reported first, then both candidates. Peers
(`taylorid.peers`) run on request, on the same protocol.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import DataError
from ..files._safe import check_output_dir, save_figure
from ..latent._model import TaylorIOModel
from .datasets import Benchmark, Record, load_benchmark, periodic_response
from .peers import PEERS, run_peer

__all__ = ["RECIPES", "SHARED", "BenchmarkResult", "Recipe", "run_benchmark"]

#: Settings every benchmark shares (the estimator's defaults, written out).
SHARED: dict[str, Any] = {
    "n_states": "auto",
    "max_order": "auto",
    "nonlinear_output": "auto",
    "feedthrough": True,
    "include_bias": True,
    "validation_fraction": 0.2,
    "max_iter": 100,
    "patience": 10,
}


@dataclass(frozen=True)
class Recipe:
    """The degrees of the Taylor terms for one benchmark, and why."""

    degrees: tuple[int, ...] = (1, 2, 3)
    note: str = ""


RECIPES: dict[str, Recipe] = {
    "silverbox": Recipe(note="shared settings; the order (2) is chosen on estimation data"),
    "emps": Recipe(note="shared settings; the order is chosen on estimation data"),
    "daisy_robot_arm": Recipe(note="shared settings; the order is chosen on estimation data"),
    "bouc_wen": Recipe(note="shared settings; the order (3) is chosen on estimation data"),
    "cascaded_tanks": Recipe(note="shared settings; the order is chosen on estimation data"),
    "wiener_hammerstein_2009": Recipe(
        note="shared settings; the order is chosen on estimation data"
    ),
}


@dataclass
class BenchmarkResult:
    """Scores on every test set: ours, the linear model of the same run, and peers."""

    name: str
    metric: str
    scores: dict[str, dict[str, float]]
    published: dict[str, Any]
    models: dict[str, TaylorIOModel] = field(default_factory=dict)
    simulations: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    def table(self) -> str:
        tests = list(next(iter(self.scores.values())))
        lines = [
            f"{self.name}: {self.metric} of the free-run simulation",
            "| model | " + " | ".join(tests) + " |",
            "|---" * (len(tests) + 1) + "|",
        ]
        for model, sc in self.scores.items():
            lines.append(f"| {model} | " + " | ".join(f"{sc[t]:.4g}" for t in tests) + " |")
        for src, sc in self.published.items():
            cells = [f"{sc[t]:.4g}" if t in sc else "–" for t in tests]
            lines.append(f"| {src} (published) | " + " | ".join(cells) + " |")
        return "\n".join(lines)


def _simulate(model: TaylorIOModel, rec: Record, bench: Benchmark) -> np.ndarray:
    """The protocol's simulation: the state from the init window, or from rest without one;
    on a periodic test, the model's periodic steady state from rest (`periodic_response`)."""

    def from_rest(U: np.ndarray) -> np.ndarray:
        return model.simulate(U, x0=model.rest_state()).y[:, 0]

    w = bench.init_window
    if rec.name in bench.periodic:
        return periodic_response(from_rest, rec.u)[0]
    if w:
        return model.predict(rec.u, rec.y, init_window=max(w, model.min_init_window))[:, 0]
    return from_rest(rec.u)


def _label(labels: dict[str, str], candidate: str) -> str:
    """A candidate's name in the benchmark's table."""
    return labels.get(candidate, f"taylorid {candidate}")


def run_benchmark(
    name: str,
    folder: str | Path,
    *,
    peers: tuple[str, ...] = (),
    out: str | Path | None = None,
    progress: Any = None,
) -> BenchmarkResult:
    """Fit on the estimation data, simulate every test set, score by the protocol.

    ``peers`` names entries of `taylorid.peers.PEERS` to run on the same protocol;
    ``progress`` gets the fit's events (`TaylorIOModel.fit`).
    """
    bench = load_benchmark(name, folder)
    recipe = RECIPES[name]
    unknown = [p for p in peers if p not in PEERS]
    if unknown:
        raise ValueError(f"unknown peer {unknown[0]!r}; choose from {', '.join(PEERS)}.")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # stabilisation notices; diagnostics_ keeps the facts
        fitted = TaylorIOModel(degrees=recipe.degrees, **SHARED).fit(
            [r.u for r in bench.train],
            [r.y for r in bench.train],
            dt=bench.ts,
            progress=progress,
        )
    labels = {
        "taylor": f"taylorid latent state, degrees {recipe.degrees}",
        "linear": "taylorid linear (same run)",
    }
    models = {_label(labels, k): m for k, m in fitted.candidates_.items()}
    scores: dict[str, dict[str, float]] = {}
    sims: dict[str, dict[str, np.ndarray]] = {}
    for label, model in models.items():
        try:
            sims[label] = {t: _simulate(model, rec, bench) for t, rec in bench.tests.items()}
        except DataError:  # no rest state to start from: that candidate cannot be run
            sims[label] = {t: np.full(len(rec.y), np.nan) for t, rec in bench.tests.items()}
        scores[label] = {t: bench.score(rec.y, sims[label][t]) for t, rec in bench.tests.items()}
    # The model the benchmark reports is the estimator's own choice: the candidate with the
    # lower held-out error on the estimation data (never judged on a test set).
    chosen = _label(labels, fitted.diagnostics_["selection"]["chosen"])
    scores = {f"taylorid (chosen on estimation data: {chosen})": scores[chosen], **scores}
    peer_info = {}
    for p in peers:
        res = run_peer(p, bench)
        scores[f"{res.name} {res.config}"] = res.scores
        peer_info[p] = {"config": res.config, "held_out": res.held_out, "seconds": res.seconds}
    result = BenchmarkResult(
        name=name,
        metric=bench.metric,
        scores=scores,
        published=bench.published,
        models=models,
        simulations=sims,
        info={
            "chosen": chosen,
            "held_out_mse": {k: m.diagnostics_["held_out_mse"] for k, m in models.items()},
            "selection": fitted.diagnostics_["selection"],
            "fit_seconds": fitted.diagnostics_["fit_seconds"],
            "recipe": recipe,
            "shared": SHARED,
            "peers": peer_info,
            "synthetic": bench.info.get("synthetic", False),
            "diagnostics": {k: m.diagnostics_ for k, m in models.items()},
        },
    )
    if out is not None:
        _figure(Path(out), bench, result)
        _reports(Path(out), bench, fitted)
    return result


def _reports(out: Path, bench: Benchmark, model: TaylorIOModel) -> None:
    """The chosen model's HTML report on each test set (`taylorid.report`), in ``out``."""
    from ..reporting._report import report

    w = max(bench.init_window or 0, model.min_init_window)
    for test, rec in bench.tests.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            report(
                model,
                (rec.u, rec.y),
                out / f"report_{bench.name}_{test}.html",
                init_window=w,
                title=f"taylorid on {bench.name}: {test}",
            )


def _figure(out: Path, bench: Benchmark, result: BenchmarkResult) -> None:
    from ..utils._optional import pyplot

    plt = pyplot()
    out = check_output_dir(out)
    label = result.info["chosen"]
    tests = list(bench.tests)
    fig, axes = plt.subplots(len(tests), 1, figsize=(9, 2.4 * len(tests)), squeeze=False)
    for ax, tname in zip(axes[:, 0], tests, strict=True):
        rec = bench.tests[tname]
        ysim = result.simulations[label][tname]
        ax.plot(rec.t, rec.y, "k", lw=0.6, label="measured")
        ax.plot(rec.t, rec.y - ysim, "r", lw=0.6, label="error (measured - simulated)")
        score = result.scores[label][tname]
        ax.set_title(f"{bench.name} {tname}: {bench.metric} = {score:.4g}", fontsize=9)
        ax.legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    save_figure(fig, out / f"benchmark_{bench.name}.png")
    plt.close(fig)
