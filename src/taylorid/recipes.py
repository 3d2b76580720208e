"""Recipes that turn a benchmark's input-output records into the state-space form, fit, score.

Input-output benchmarks have no measured states. The recipe used for all of
them here is a discrete-time polynomial state-space model on lagged outputs:
``x[k] = [y[k], y[k-1], ..., y[k-na+1]]``, inputs ``[u[k], ..., u[k-nb+1]]``,
``x1[k+1] = f(x[k], u[k])`` a Taylor polynomial and the other states shifts
(fitted, and exact to rounding). Discrete time serves these records better
than continuous time: Silverbox has about 9 samples per period of its
resonance, where estimated second derivatives are too poor for an
equation-error fit (a continuous-time fit from fourth-order differences
simulates at 16.8 mV on the multisine; the discrete one at 4.4 mV before
refinement), and EMPS's closed-loop signals are dominated by the sampling
grid's controller. The linear-algebra fit is then refined by the free-run
simulation error (`taylorid.refine`), which is what the benchmarks score.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .datasets import Benchmark, Record, load_benchmark
from .exceptions import IllConditionedWarning
from .model import TaylorModel
from .refine import batched_rk4, refine_simulation_error

__all__ = ["RECIPES", "Recipe", "run_benchmark"]


@dataclass(frozen=True)
class Recipe:
    """Model form, lags, degrees and refinement settings for one benchmark.

    ``kind="lagged"``: discrete time on lagged outputs and inputs (``na``,
    ``nb``). ``kind="mechanical"``: continuous time, states ``[q, q']`` with
    ``q'`` (and the smoothed ``q``) from the Whittaker smoother, basis degrees
    plus ``tanh(q'/friction_scale)`` for Coulomb friction.
    """

    na: int
    nb: int
    degrees: tuple[int, ...]
    include_bias: bool = True
    refine_samples: int = 16384
    refine_nfev: int = 15
    kind: str = "lagged"
    friction_scale: float = 0.0
    note: str = ""


RECIPES: dict[str, Recipe] = {
    "silverbox": Recipe(2, 2, (1, 3), note="odd cubic stiffness: degrees 1 and 3, plus offsets"),
    "emps": Recipe(
        0,
        0,
        (1,),
        refine_samples=24841,
        kind="mechanical",
        friction_scale=0.002,
        note="M q'' = tau - Fv q' - Fc sign(q') - offset: degree 1, bias, tanh(q'/2 mm/s)",
    ),
    "daisy_robot_arm": Recipe(4, 4, (1,), refine_samples=512, note="near-linear flexible modes"),
    "bouc_wen": Recipe(2, 2, (1, 3), note="hysteresis has no finite Taylor series; cubic terms"),
}


def lagged(rec: Record, na: int, nb: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Lagged-output states (K, na), lagged inputs (K, nb * m) and the first sample index."""
    y, u = rec.y, rec.u
    k0 = max(na, nb) - 1
    K = len(y) - k0
    X = np.column_stack([y[k0 - i : k0 - i + K] for i in range(na)])
    U = np.column_stack([u[k0 - i : k0 - i + K] for i in range(nb)])
    return X, U, k0


@dataclass
class BenchmarkResult:
    """Scores on every test set, for the recipe's model and the linear baseline."""

    name: str
    metric: str
    scores: dict[str, dict[str, float]]
    published: dict[str, Any]
    models: dict[str, TaylorModel] = field(default_factory=dict)
    simulations: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    def table(self) -> str:
        tests = list(next(iter(self.scores.values())))
        lines = [
            f"{self.name}: {self.metric} of the free-run simulation",
            "| model | " + " | ".join(tests) + " |",
        ]
        lines.append("|---" * (len(tests) + 1) + "|")
        for model, sc in self.scores.items():
            lines.append(f"| {model} | " + " | ".join(f"{sc[t]:.4g}" for t in tests) + " |")
        for src, sc in self.published.items():
            lines.append(
                f"| {src} (published) | "
                + " | ".join(f"{sc[t]:.4g}" if t in sc else "–" for t in tests)
                + " |"
            )
        return "\n".join(lines)


def _describe(recipe: Recipe) -> str:
    if recipe.kind == "mechanical":
        extra = f" + tanh(q'/{recipe.friction_scale:g})" if recipe.friction_scale else ""
        return f"continuous [q, q'], degrees {recipe.degrees}{extra}"
    lin = " (linear)" if recipe.degrees == (1,) else ""
    return f"discrete, {recipe.na} output / {recipe.nb} input lags, degrees {recipe.degrees}{lin}"


def _mechanical_states(rec: Record) -> np.ndarray:
    from .derivatives import Whittaker

    est = Whittaker()
    v, _ = est(rec.y, rec.t)
    return np.column_stack([est.x_smooth_[:, 0], v])


def _simulate(model: TaylorModel, rec: Record, recipe: Recipe) -> np.ndarray:
    if recipe.kind == "mechanical":
        x0 = _mechanical_states(rec)[0]  # from the protocol's initialisation window
        return batched_rk4(model, model.coef_[None], x0[None], rec.u, rec.ts)[:, 0, 0]
    X, U, k0 = lagged(rec, recipe.na, recipe.nb)
    S = batched_rk4(model, model.coef_[None], X[0][None], U, rec.ts)[:, 0, 0]
    return np.concatenate([rec.y[:k0], S])  # the first k0 samples are the initial state


def _fit(
    bench: Benchmark, recipe: Recipe, degrees: tuple[int, ...], refine: bool, extras: bool = True
) -> TaylorModel:
    if recipe.kind == "mechanical":
        from .basis import Term
        from .derivatives import Whittaker

        Xs = [_mechanical_states(rec) for rec in bench.train]
        extra = (
            [Term("tanh", 1, recipe.friction_scale)] if recipe.friction_scale and extras else None
        )
        model = TaylorModel(
            degrees=degrees,
            include_bias=recipe.include_bias,
            extra_terms=extra,
            differentiation=Whittaker(),
        ).fit(
            Xs,
            [rec.u for rec in bench.train],
            t=[rec.t for rec in bench.train],
            state_names=["q", "q_dot"],
            input_names=["u"],
        )
        if refine:
            n = recipe.refine_samples
            records = [
                (X[0], rec.u[:n], rec.y[:n], bench.ts)
                for X, rec in zip(Xs, bench.train, strict=True)
            ]
            res = refine_simulation_error(
                model, records, rows=[1], skip=bench.init_window, max_nfev=recipe.refine_nfev
            )
            model = res.model
        return model
    Xs, Us = [], []
    for rec in bench.train:
        X, U, _ = lagged(rec, recipe.na, recipe.nb)
        Xs.append(X)
        Us.append(U)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IllConditionedWarning)
        model = TaylorModel(degrees=degrees, include_bias=recipe.include_bias, time="discrete").fit(
            Xs,
            Us,
            state_names=[f"y[k-{i}]" if i else "y[k]" for i in range(recipe.na)],
            input_names=[
                f"u{j}[k-{i}]" if i else f"u{j}[k]"
                for i in range(recipe.nb)
                for j in range(bench.train[0].u.shape[1])
            ],
        )
    if refine:
        n = recipe.refine_samples
        records = [(X[0], U[:n], X[:n, 0], bench.ts) for X, U in zip(Xs, Us, strict=True)]
        res = refine_simulation_error(
            model, records, rows=[0], skip=bench.init_window, max_nfev=recipe.refine_nfev
        )
        model = res.model
        model.diagnostics_["refine_cost"] = (res.cost_before, res.cost_after)
    return model


def run_benchmark(
    name: str,
    folder: str | Path,
    *,
    refine: bool = True,
    out: str | Path | None = None,
) -> BenchmarkResult:
    """Fit the recipe's model and a linear one on the estimation data; score every test set."""
    bench = load_benchmark(name, folder)
    recipe = RECIPES[name]
    scores: dict[str, dict[str, float]] = {}
    sims: dict[str, dict[str, np.ndarray]] = {}
    models = {}
    variants = [(f"taylorid {_describe(recipe)}", recipe.degrees, True)]
    if recipe.degrees != (1,) or recipe.friction_scale:
        variants.append(("taylorid linear (degree 1 only)", (1,), False))
    for label, degs, extras in variants:
        model = _fit(bench, recipe, degs, refine, extras)
        models[label] = model
        scores[label], sims[label] = {}, {}
        for tname, rec in bench.tests.items():
            ysim = _simulate(model, rec, recipe)
            sims[label][tname] = ysim
            scores[label][tname] = bench.score(rec.y, ysim)
    result = BenchmarkResult(
        name=name,
        metric=bench.metric,
        scores=scores,
        published=bench.published,
        models=models,
        simulations=sims,
        info={"recipe": recipe, "refined": refine, "synthetic": bench.info.get("synthetic", False)},
    )
    if out is not None:
        _figure(Path(out), bench, result)
    return result


def _figure(out: Path, bench: Benchmark, result: BenchmarkResult) -> None:
    from ._optional import pyplot

    plt = pyplot()
    out.mkdir(parents=True, exist_ok=True)
    label = next(iter(result.simulations))
    tests = list(bench.tests)
    fig, axes = plt.subplots(len(tests), 1, figsize=(9, 2.4 * len(tests)), squeeze=False)
    for ax, tname in zip(axes[:, 0], tests, strict=True):
        rec = bench.tests[tname]
        ysim = result.simulations[label][tname]
        ax.plot(rec.t, rec.y, "k", lw=0.6, label="measured")
        ax.plot(rec.t, rec.y - ysim, "r", lw=0.6, label="error (measured - simulated)")
        ax.set_title(
            f"{bench.name} {tname}: {bench.metric} = {result.scores[label][tname]:.4g}", fontsize=9
        )
        ax.legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out / f"benchmark_{bench.name}.png", dpi=90)
    plt.close(fig)
