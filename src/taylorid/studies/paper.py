"""The paper's sample-selection study (Section 4), reproduced and answered with data.

`reproduce` fits the flexible-joint robot with the paper's exact solver
(L = 62 samples, square A, degrees 1 and 3) under the four factors of
Section 4 (start point, test signal, sample spacing, successive vs random
samples), adds two rows of ours (``d_optimal`` samples, least squares over
all samples), and scores every fit by the error of ``f~_i`` against the true
``f_i`` on a validation trajectory from an experiment not used for fitting
(a 0.1-6 Hz chirp). It then tests the paper's closing claim ("samples should
maximise |det A|") over random 62-sample subsets with a rank correlation.
"""

from __future__ import annotations

import csv
import io
import json
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..basis._library import MonomialLibrary
from ..design import signals
from ..exceptions import DataError, IllConditionedWarning
from ..files._safe import atomic_write_text, check_output_dir, save_figure
from ..reporting import metrics
from ..solvers._solvers import ExactSolver, LeastSquares
from ..state._model import TaylorModel
from .systems import FlexibleJointRobot, SimulatedData, paper_test

__all__ = ["NoiseStudyResult", "StudyResult", "noise_study", "reproduce"]

DEGREES = (1, 3)


@dataclass
class StudyResult:
    """Rows of the configuration table and the rank-correlation test."""

    rows: list[dict[str, Any]]
    correlation: dict[str, Any]
    files: list[Path] = field(default_factory=list)

    def markdown(self) -> str:
        """The table as Markdown (NRMSE of f~_i per state, lower is better)."""
        head = (
            "| configuration | test | Start | Sa | samples | log10\\|det A\\| | scaled "
            "| cond | rank | NRMSE f1 | f2 | f3 | f4 | f5 | mean |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
        )
        lines = [head]
        for r in self.rows:
            lines.append(
                f"| {r['config']} | {r['test']} | {r['start']} | {r['spacing']} | {r['selection']} "
                f"| {_fmt(r['log10_abs_det'])} | {_fmt(r['log10_abs_det_scaled'])} "
                f"| {r['cond']:.3g} | {r['rank']} "
                + " ".join(f"| {r[f'nrmse_f{i}']:.3g}" for i in range(1, 6))
                + f" | {r['nrmse_mean']:.3g} |"
            )
        return "\n".join(lines)

    def summary(self) -> str:
        """The rank-correlation findings in words."""
        out = []
        for c in self.correlation["by_noise"]:
            out.append(
                f"noise {c['noise'] * 100:g} %: Spearman rho(log10|det A|, validation NRMSE) = "
                f"{c['spearman_rho']:.3f} (p = {c['p_value']:.2g}) over {c['n_subsets']} random "
                f"62-sample subsets ({c['n_singular']} numerically singular); best random "
                f"subset NRMSE {c['best_random_nrmse']:.3g}, median "
                f"{c['median_random_nrmse']:.3g}; d_optimal NRMSE {c['d_optimal_nrmse']:.3g} "
                f"(log10|det A| {c['d_optimal_log10_det']:.1f} vs best random "
                f"{c['max_random_log10_det']:.1f}); least squares NRMSE {c['lstsq_nrmse']:.3g}."
            )
        return "\n".join(out)


def _fmt(v: float) -> str:
    if np.isnan(v):
        return "–"
    return f"{v:.1f}" if np.isfinite(v) else str(v)


def _validation_error(model: TaylorModel, val: SimulatedData) -> dict[str, float]:
    pred = model.predict(val.x_measured, val.u)
    true = val.x_dot
    out: dict[str, float] = {}
    nr = metrics.nrmse(true, pred)
    rm = metrics.rmse(true, pred)
    mx = metrics.max_abs_error(true, pred)
    for i in range(5):
        out[f"nrmse_f{i + 1}"] = float(nr[i])
        out[f"rmse_f{i + 1}"] = float(rm[i])
        out[f"maxabs_f{i + 1}"] = float(mx[i])
    out["nrmse_mean"] = float(np.mean(nr))
    return out


def _noisy_copy(d: SimulatedData, noise: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """States and derivatives with Gaussian noise of ``noise * std`` per column."""
    if not noise:
        return d.x, d.x_dot
    rng = np.random.default_rng(seed)
    x = d.x + noise * np.std(d.x, axis=0) * rng.standard_normal(d.x.shape)
    xd = d.x_dot + noise * np.std(d.x_dot, axis=0) * rng.standard_normal(d.x.shape)
    return x, xd


def _fit(x: np.ndarray, u: np.ndarray, xd: np.ndarray, solver: Any) -> TaylorModel:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IllConditionedWarning)
        return TaylorModel(degrees=DEGREES, solver=solver).fit(x, u, x_dot=xd)


def reproduce(
    out: str | Path | None = None,
    *,
    duration: float = 10.0,
    dt: float = 1e-3,
    n_random: int = 200,
    noise_levels: tuple[float, ...] = (0.0, 0.01),
    spacings: tuple[int, ...] = (1, 5, 20, 100),
    figures: bool = True,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> StudyResult:
    """Run the study; write ``study.csv``, ``study.md``, ``correlation.json``, figures to ``out``.

    Parameters
    ----------
    out : path, optional
        Output folder (created). Nothing is written when ``None``.
    duration, dt : float
        Length and sampling interval of each experiment (s).
    n_random : int
        Random 62-sample subsets for the rank-correlation test.
    noise_levels : tuple of float
        Relative measurement noise on states and derivatives for that test.
    spacings : tuple of int
        Sample spacings (the paper's Sa) to compare.
    figures : bool
        Write one figure per configuration (needs matplotlib).
    progress : callable, optional
        Called as ``progress(message, done, total)`` before each step.
    """
    robot = FlexibleJointRobot()
    n_configs = 14 + len(spacings)
    n_figures = n_configs if figures and out is not None else 0
    steps = {"done": 0, "total": 1 + n_configs + len(noise_levels) + n_figures + 1}

    def say(msg: str) -> None:
        if progress is not None:
            progress(msg, steps["done"], steps["total"])
        steps["done"] += 1

    say("simulating the three paper tests and the validation chirp")
    data = {}
    for k in (1, 2, 3):
        e = paper_test(k, duration=duration, dt=dt, seed=seed)
        data[k] = robot.simulate(e.t, e.u)
    t_val = data[1].t
    u_val = signals.chirp(t_val, f0=0.1, f1=6.0, amplitude=1.0)
    val = robot.simulate(t_val, u_val)
    L = 62

    configs: list[tuple[str, int, int | None, int | None, str, Any]] = []
    for start in (1, 10, 100):
        configs.append((f"Start={start}", 1, start, 1, "successive", None))
    for test in (2, 3):
        configs.append((f"Test={test}", test, 10, 1, "successive", None))
    for sa in spacings:
        configs.append((f"Sa={sa}", 2, 1, sa, "successive", None))
    for test in (1, 2, 3):
        configs.append((f"random Test={test}", test, None, None, "random", None))
    for test in (1, 2, 3):
        configs.append((f"d_optimal Test={test}", test, None, None, "d_optimal", None))
    for test in (1, 2, 3):
        configs.append((f"lstsq Test={test}", test, None, None, "all (least squares)", None))

    rows: list[dict[str, Any]] = []
    models: dict[str, TaylorModel] = {}
    for name, test, start, sa, sel, _ in configs:
        d = data[test]
        n = len(d.t)
        if sel == "successive":
            if (start - 1) + sa * (L - 1) >= n:
                continue
            solver: Any = ExactSolver(
                selection="contiguous", start=start - 1, spacing=sa, allow_singular=True
            )
        elif sel == "random":
            solver = ExactSolver(selection="random", seed=seed, allow_singular=True)
        elif sel == "d_optimal":
            solver = ExactSolver(selection="d_optimal")
        else:
            solver = LeastSquares()
        say(f"fitting {name}")
        try:
            model = _fit(d.x, d.u, d.x_dot, solver)
        except DataError as exc:  # d_optimal on a rank-deficient basis
            row = _failed_row(name, test, start, sa, sel, str(exc))
            theta = MonomialLibrary(DEGREES).fit_transform(np.hstack([d.x, d.u]))
            row["rank"] = int(np.linalg.matrix_rank(theta / np.linalg.norm(theta, axis=0)))
            rows.append(row)
            continue
        diag = model.diagnostics_
        row = {
            "config": name,
            "test": test,
            "start": "" if start is None else start,
            "spacing": "" if sa is None else sa,
            "selection": sel,
            "log10_abs_det": diag.get("log10_abs_det", float("nan")),
            "log10_abs_det_scaled": diag.get("log10_abs_det_scaled", float("nan")),
            "cond": diag["cond"],
            "rank": diag["rank"],
            **_validation_error(model, val),
        }
        rows.append(row)
        models[name] = model

    # configurations skipped for lack of samples have no figure
    steps["total"] = steps["done"] + len(noise_levels) + (len(models) if n_figures else 0) + 1
    correlation = _rank_correlation(data[3], val, n_random, noise_levels, seed, say)
    result = StudyResult(rows=rows, correlation=correlation)
    if out is not None:
        result.files = _write(Path(out), result, models, val, figures, say)
    say("done")
    return result


def _failed_row(name: str, test: int, start: Any, sa: Any, sel: str, why: str) -> dict[str, Any]:
    row: dict[str, Any] = {
        "config": name,
        "test": test,
        "start": "" if start is None else start,
        "spacing": "" if sa is None else sa,
        "selection": sel,
        "log10_abs_det": float("-inf"),
        "log10_abs_det_scaled": float("-inf"),
        "cond": float("inf"),
        "rank": "",
        "nrmse_mean": float("inf"),
        "error": why,
    }
    for i in range(1, 6):
        row[f"nrmse_f{i}"] = row[f"rmse_f{i}"] = row[f"maxabs_f{i}"] = float("inf")
    return row


def _rank_correlation(
    fit_data: SimulatedData,
    val: SimulatedData,
    n_random: int,
    noise_levels: tuple[float, ...],
    seed: int,
    say: Callable[[str], None] = lambda msg: None,
) -> dict[str, Any]:
    from scipy.stats import spearmanr

    from ..design.sampling import d_optimal, log10_abs_det

    by_noise = []
    n = len(fit_data.t)
    rng = np.random.default_rng(seed + 1)
    subsets = [np.sort(rng.choice(n, 62, replace=False)) for _ in range(n_random)]
    for noise in noise_levels:
        say(f"rank correlation, {n_random} random subsets, noise {noise * 100:g} %")
        x, xd = _noisy_copy(fit_data, noise, seed + 2)
        theta = MonomialLibrary(DEGREES).fit_transform(np.hstack([x, fit_data.u]))
        dets, errs, n_singular = [], [], 0
        for idx in subsets:
            model = _fit(x, fit_data.u, xd, ExactSolver(selection=idx, allow_singular=True))
            n_singular += bool(model.diagnostics_["singular"])
            dets.append(log10_abs_det(theta, idx, scaled=False))
            errs.append(_validation_error(model, val)["nrmse_mean"])
        idx_opt = d_optimal(theta)
        m_opt = _fit(x, fit_data.u, xd, ExactSolver(selection=idx_opt))
        m_ls = _fit(x, fit_data.u, xd, LeastSquares())
        rho, p = spearmanr(dets, errs)
        errs_arr = np.array(errs)
        by_noise.append(
            {
                "noise": noise,
                "n_subsets": len(errs),
                "n_singular": n_singular,
                "spearman_rho": float(rho),
                "p_value": float(p),
                "best_random_nrmse": float(errs_arr.min()),
                "median_random_nrmse": float(np.median(errs_arr)),
                "max_random_log10_det": float(np.max(dets)),
                "d_optimal_nrmse": _validation_error(m_opt, val)["nrmse_mean"],
                "d_optimal_log10_det": log10_abs_det(theta, idx_opt, scaled=False),
                "d_optimal_beats_best_random": bool(
                    _validation_error(m_opt, val)["nrmse_mean"] < errs_arr.min()
                ),
                "lstsq_nrmse": _validation_error(m_ls, val)["nrmse_mean"],
            }
        )
    return {"fit_test": 3, "by_noise": by_noise}


def _write(
    out: Path,
    result: StudyResult,
    models: dict[str, TaylorModel],
    val: SimulatedData,
    figures: bool,
    say: Callable[[str], None],
) -> list[Path]:
    out = check_output_dir(out)
    files = []
    keys: list[str] = []
    for r in result.rows:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    w.writeheader()
    w.writerows(result.rows)
    atomic_write_text(out / "study.csv", buf.getvalue())
    files.append(out / "study.csv")
    atomic_write_text(out / "study.md", result.markdown() + "\n\n" + result.summary() + "\n")
    files.append(out / "study.md")
    text = json.dumps(result.correlation, indent=2) + "\n"
    atomic_write_text(out / "correlation.json", text)
    files.append(out / "correlation.json")
    if figures:
        from ..utils._optional import pyplot

        plt = pyplot()
        for r in result.rows:
            model = models.get(r["config"])
            if model is None:
                continue
            say(f"figure {r['config']}")
            pred = model.predict(val.x, val.u)
            fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
            for ax, i in zip(axes, (0, 1), strict=True):
                ax.plot(val.t, val.x_dot[:, i], "k", lw=1.2, label=f"f{i + 1} (true)")
                ax.plot(val.t, pred[:, i], "r--", lw=1.0, label=f"f~{i + 1} (identified)")
                ax.set_ylabel(f"f{i + 1}")
                ax.legend(loc="upper right", fontsize=8)
            axes[-1].set_xlabel("t [s] (validation chirp)")
            fig.suptitle(
                f"{r['config']}  Start={r['start']} Sa={r['spacing']} Test={r['test']}  "
                f"log10|det A| = {_fmt(r['log10_abs_det'])}",
                fontsize=10,
            )
            fig.tight_layout()
            path = out / f"fig_{_slug(r['config'])}.png"
            save_figure(fig, path)
            plt.close(fig)
            files.append(path)
    return files


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_").lower()


# --------------------------------------------------------------------------------------
# From noisy logs: derivative estimators and the integral form, side by side.

NOISE_ESTIMATORS: tuple[str, ...] = (
    "fd",
    "fd4",
    "savgol",
    "spline",
    "kalman",
    "whittaker",
    "integral",
    "integral-simpson",
)


@dataclass
class NoiseStudyResult:
    """Rows ``{estimator, noise, deriv_nrmse_*, one_step_nrmse_*, free_run_nrmse_th1, ...}``."""

    rows: list[dict[str, Any]]

    def markdown(self) -> str:
        head = (
            "| noise | estimator | derivative NRMSE th1' | th1_dot' | th2' | th2_dot' "
            "| one-step NRMSE f1 | f2 | f3 | f4 | free-run NRMSE th1 |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|"
        )
        lines = [head]
        for r in self.rows:
            d = " | ".join(
                "–" if np.isnan(r[f"deriv_nrmse_{i}"]) else f"{r[f'deriv_nrmse_{i}']:.3g}"
                for i in range(1, 5)
            )
            o = " | ".join(f"{r[f'one_step_nrmse_{i}']:.3g}" for i in range(1, 5))
            fr = f"{r['free_run_nrmse_th1']:.3g}" + ("" if r["free_run_success"] else " (stopped)")
            lines.append(f"| {r['noise'] * 100:g} % | {r['estimator']} | {d} | {o} | {fr} |")
        return "\n".join(lines)


def _estimator_model(name: str) -> TaylorModel:
    from ..differentiation._estimators import FiniteDifference, SavitzkyGolay, get_differentiator

    if name == "integral":
        return TaylorModel(formulation="integral", window=20)
    if name == "integral-simpson":
        return TaylorModel(formulation="integral", window=20, quadrature="simpson")
    if name == "fd4":
        return TaylorModel(differentiation=FiniteDifference(order=4))
    if name == "savgol":
        return TaylorModel(differentiation=SavitzkyGolay(window=21, polyorder=3))
    return TaylorModel(differentiation=get_differentiator(name))


def noise_study(
    *,
    noise_levels: tuple[float, ...] = (0.01, 0.05),
    estimators: tuple[str, ...] = NOISE_ESTIMATORS,
    duration: float = 10.0,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> NoiseStudyResult:
    """Fit the robot from noisy logs of Test 3 and validate on Test 2, per estimator.

    Gaussian noise of ``noise * std`` is added to every measured state
    (fitting and validation logs alike). The model is the mechanical part,
    states ``[th1, th1', th2, th2']`` with the measured current ``Ia`` as its
    input: with the rig's 0.18 mH armature, ``-R/La`` = -14,400 rad/s, so
    ``Ia'`` cannot be estimated from 1 kHz noisy samples by any estimator
    (NRMSE about 1 for all of them), and a five-state model fitted to it is
    unstable in free run. The free run is driven by the noisy validation
    current and scored on the true ``th1`` over the whole validation record.
    """
    total, done = len(noise_levels) * len(estimators), 0
    robot = FlexibleJointRobot()
    fe, ve = paper_test(3, duration=duration, seed=seed), paper_test(2, duration=duration)
    fit, val = robot.simulate(fe.t, fe.u), robot.simulate(ve.t, ve.u)
    rows = []
    for noise in noise_levels:
        rng = np.random.default_rng(seed + 10)
        xn = fit.x + noise * fit.x.std(axis=0) * rng.standard_normal(fit.x.shape)
        vn = val.x + noise * val.x.std(axis=0) * rng.standard_normal(val.x.shape)
        for name in estimators:
            if progress is not None:
                progress(f"noise {noise * 100:g} %: {name}", done, total)
            done += 1
            model = _estimator_model(name)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                model.fit(
                    xn[:, :4],
                    xn[:, 4:5],
                    t=fit.t,
                    state_names=["th1", "th1_dot", "th2", "th2_dot"],
                    input_names=["Ia"],
                )
                deriv = np.full(4, np.nan)
                if not name.startswith("integral"):
                    est = model.differentiation_
                    d, valid = est(xn[:, :4], fit.t)
                    deriv = metrics.nrmse(fit.x_dot[valid, :4], d[valid])
                one = metrics.nrmse(val.x_dot[:, :4], model.predict(val.x[:, :4], val.x[:, 4:5]))
                sim = model.simulate(vn[:, 4:5], t=val.t, x0=val.x[0, :4])
            k = len(sim.t)
            free = float(metrics.nrmse(val.x[:k, 0], sim.x[:, 0])[0]) if k > 10 else float("inf")
            row: dict[str, Any] = {"estimator": name, "noise": noise}
            for i in range(4):
                row[f"deriv_nrmse_{i + 1}"] = float(deriv[i])
                row[f"one_step_nrmse_{i + 1}"] = float(one[i])
            row["free_run_nrmse_th1"] = free if sim.success else max(free, 1.0)
            row["free_run_success"] = bool(sim.success)
            row["free_run_seconds"] = float(sim.t[-1] - sim.t[0])
            rows.append(row)
    return NoiseStudyResult(rows)
