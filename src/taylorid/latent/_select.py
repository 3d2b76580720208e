"""Which refined candidate a `TaylorIOModel` fit returns: the best on held-out data.

Every candidate is refined by the same simulation-error stages on the same
windows, then judged as a user runs a model on a record like the estimation one:
the state from the record's first samples (`window_state`, what
``predict(init_window=...)`` does), then one free run of the whole record, scored
on its held-out blocks (`held_out_free_run`; the lagged form reads its state from
the measured lags). The stages' stress test ranks their iterates by the same
score (`taylorid.latent._stages.held_out_mse`). The returned model is the one
with the lowest held-out error, so it is never worse there than the linear model
refined the same way: Taylor terms must earn their place on data they were not
fitted to.

The candidates: the linear model and the Taylor basis asked for (with Tikhonov
regularisation too, on data-poor fits); all degrees but the top one when no Taylor
candidate beats the linear model (a cubic that escapes); and branches on learned
directions (`BranchedStructure`, and `BranchedLaggedStructure` in the lagged form) on
the linear model and on the best other candidate, each started from that candidate's
refined parameters (the branches' weights as large as the start's held-out error
allows, `_branch_start`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..simulation._windows import Windows
from ..structures import (
    START_SHAPE,
    START_WEIGHT,
    add_branches,
    add_hysteresis,
    hysteresis_trajectory,
    loop,
)
from ..utils._progress import labelled, say
from ._budget import out_of_time
from ._settings import OVERRULE, FitPlan, Settings
from ._stages import RACE_REACH, held_out_mse, passed_stress_test, refine

__all__ = ["Choice", "branch_kinds", "describe_branches", "refine_and_select", "sibling"]

#: The branches' start weights, tried largest first (`_branch_start`) ...
START_WEIGHTS = (START_WEIGHT, 1e-4, 1e-5, 1e-6)
#: ... until the start's held-out error is within this factor of the model it extends.
START_TOLERANCE = 2.0
#: A held-out MSE (outputs scaled to unit deviation) below this is a free run's rounding:
#: a model there is exact, and one more state has nothing to halve.
EXACT = 1e-12
#: A lagged form's branch directions start at one of these multiples of unit deviation
#: (`_one_step_branches`): along a difference of lags (a velocity), from a smooth drag to
#: a friction's near-sign; along a level, a saturation's knee at one or a third of a
#: deviation (a near-sign of a level is a relay, and its slope at rest destabilises).
BRANCH_SHARPNESS = (1.0, 3.0, 10.0, 30.0, 100.0)
LEVEL_SHARPNESS = (1.0, 3.0)
#: The hysteresis' start grid (`_hysteresis_start`): loop shapes ``(beta, gamma)``, from
#: loading that saturates first (``gamma > 0``: at ``1 / (beta + gamma)``) to loading that
#: stiffens first (``gamma < 0``; bounded loops all, ``beta > |gamma|``) ...
HYSTERESIS_SHAPES = tuple((b, r * b) for b in (0.25, 0.5, 1.0, 2.0) for r in (-0.8, -0.3, 0.3, 0.8))
#: ... and drive scales, times the one in which a typical swing is 2.
HYSTERESIS_SCALES = (0.25, 1.0, 4.0)


@dataclasses.dataclass
class Choice:
    """The selection's result: the winner's name, structure and parameters, and the others."""

    name: str
    form: Any
    theta: np.ndarray
    refined: dict[str, tuple[Any, np.ndarray]]
    plans: dict[str, FitPlan] = dataclasses.field(default_factory=dict)  # each one's windows
    ridges: dict[str, Any] = dataclasses.field(default_factory=dict)  # each one's penalty


def refine_and_select(
    s: Settings,
    candidates: dict[str, tuple],
    plan: FitPlan,
    diag: dict[str, Any],
) -> Choice:
    """Refine each candidate by simulation error; return the lowest held-out error.

    A candidate is ``(structure, start)`` or ``(structure, start, (alpha, weights))``
    for a Tikhonov-regularised refinement (`minimise`).

    ``diag`` gets, per candidate, its stages, stress test, held-out MSE and size
    (``diag["candidates"]``), and ``diag["selection"]``: the winner and why. The
    winner's own entries (stages, stress test, held-out MSE, effective parameters)
    are also at the top level of ``diag``, where a single fit puts them.
    """
    table: dict[str, dict[str, Any]] = {}
    refined: dict[str, tuple[Any, np.ndarray]] = {}
    ridges: dict[str, Any] = {}  # each candidate's regularisation (None: none)
    plans: dict[str, FitPlan] = {}  # the windows each was refined on

    def candidate(
        name: str, form: Any, theta0: np.ndarray, ridge: Any = None, s: Settings = s, on=plan,
        target: float | None = None,
    ):  # fmt: skip
        if name in plan.refined:  # refined when the order was chosen
            form, theta, table[name] = plan.refined[name]
        elif refined and out_of_time(f"the candidate {name!r}"):
            return  # the first candidate is always scored; the budget is spent
        else:  # its held-out MSE is the one the stages' stress test ranked by
            if target is None:  # the race: the best refined so far (none for the first)
                target = min((v["held_out_mse"] for k, v in table.items() if passed(k)),
                             default=None)  # fmt: skip
            with labelled(candidate=name):
                theta, table[name] = refine(s, form, theta0, on, ridge, target)
                say("candidate", held_out=float(table[name]["held_out_mse"]),
                    seconds=float(table[name]["seconds"]))  # fmt: skip
        refined[name], ridges[name], plans[name] = (form, theta), ridge, on

    def passed(k: str) -> bool:
        return passed_stress_test(table[k])

    for name, (form, theta0, *ridge) in candidates.items():
        candidate(name, form, theta0, ridge[0] if ridge else None)
    linear_mse = table["linear"]["held_out_mse"] if "linear" in table else np.inf
    if not any(passed(k) and table[k]["held_out_mse"] < linear_mse for k in table):
        for name, (form, theta0, *ridge) in plan.fallbacks.items():  # lower degrees
            candidate(name, form, theta0, ridge[0] if ridge else None)
    bases = _branch_bases(s, refined, ridges, table, passed, s.branches)
    warm = dataclasses.replace(s, max_iter=max(s.max_iter // 2, 1) if s.max_iter else 0)
    if bases:
        r = plan.branch_directions.shape[1]
        kinds = branch_kinds(s, r)
        V = plan.branch_directions[:, np.arange(len(kinds)) % r]
    for base, form, theta, ridge in bases:
        name = f"{base} + {describe_branches(kinds)}"
        if out_of_time(f"the candidate {name!r}"):
            continue  # its start costs held-out runs too
        bform, btheta = _branch_start(form, theta, kinds, V, plan, table[base]["held_out_mse"])
        if ridge is not None:  # the Taylor terms keep their penalty; the branches go free
            ridge = (ridge[0], np.r_[ridge[1], np.zeros(bform.n_params - form.n_params)])
        candidate(name, bform, btheta, ridge, warm)  # warm start
    short = {}  # hysteresis candidates that did not halve the error of the one they extend
    best = _branch_bases(s, refined, ridges, table, passed, s.hysteresis)[-1:]
    for base, form, theta, ridge in best:  # the best so far: on the linear model where others
        # won, it never won on the four benchmarks and costs a refinement (Silverbox, 13 s)
        if form.lib_f.terms_ or form.lib_g.terms_:
            continue  # extra terms (Python callables) have no place for the loop's state
        name = f"{base} + hysteresis state"  # in the race to halve its base's error
        if out_of_time(f"the candidate {name!r}"):
            continue
        hform, htheta, hplan = _hysteresis_start(form, theta, plan, table[base]["held_out_mse"])
        if ridge is not None:
            ridge = (ridge[0], np.r_[ridge[1], np.zeros(hform.n_params - form.n_params)])
        candidate(name, hform, htheta, ridge, warm, hplan, OVERRULE * table[base]["held_out_mse"])
        e, e_base = table[name]["held_out_mse"], table[base]["held_out_mse"]
        if not (e_base > EXACT and e < OVERRULE * e_base):  # halved, and above rounding
            short[name] = base
    errors = {k: v["held_out_mse"] for k, v in table.items()}
    bounded = {k for k in table if passed(k)}
    pool = {k: e for k, e in errors.items() if np.isfinite(e) and k in bounded - set(short)}
    if not pool:  # nothing passed the stress test: the lowest error, with robust's warning
        pool = {k: e for k, e in errors.items() if np.isfinite(e)} or {list(candidates)[-1]: 0}
    chosen = min(pool, key=lambda k: pool[k])
    diag["candidates"] = table
    diag["selection"] = {
        "held_out_mse": errors,
        "bounded": sorted(bounded),
        "not_kept": {k: f"did not halve the held-out error of {b!r}" for k, b in short.items()},
        "chosen": chosen,
        "race": {k: _race(v) for k, v in table.items()},
        "reason": _reason(chosen, {k: e for k, e in errors.items() if k not in short}, bounded)
        + "".join(f"; {k!r} did not halve the error of {b!r}" for k, b in short.items()),
    }
    diag.update(table[chosen])
    form, theta = refined[chosen]
    return Choice(chosen, form, theta, refined, plans, ridges)


def _race(d: dict[str, Any]) -> dict[str, Any]:
    """What a candidate cost in the selection and where it stopped (`RACE_REACH`)."""
    race = d.get("race") or {}
    stages = len(d.get("stages", ()))
    stopped = None if race.get("went_on", True) else (
        f"after stage {race['after_stage']}: held-out {race['held_out_mse']:.3g}, more than "
        f"{RACE_REACH:g} times the {race['target']:.3g} it had to beat"
    )  # fmt: skip
    return {"seconds": float(d.get("seconds", 0.0)), "stages": stages, "stopped": stopped}


def _branch_start(
    form: Any, theta: np.ndarray, kinds: tuple[str, ...], V: np.ndarray, plan: FitPlan, base: float
) -> tuple[Any, np.ndarray]:
    """The branched structure and its start: the largest weights of `START_WEIGHTS` whose
    held-out error is within `START_TOLERANCE` of the model it extends (else the smallest).

    Branches need weights large enough to grow from (the fit is bilinear in ``W`` and
    ``V``), yet a plant with an integrator turns the smallest offset into a drift: on
    EMPS, weights of 1e-3 made the start's held-out free run thousands of times worse
    than the cubic it extends, and its refinement never recovered (51 mm against 4.97).
    """
    W = None
    if form.run_start(1):  # its states are the measured lags: the paper's step gives W and V
        V, W = _one_step_branches(form, theta, kinds, V, plan)
    for w in START_WEIGHTS if W is None else [W * 10.0**-k for k in range(4)]:
        bform, btheta = add_branches(form, theta, kinds, V, W=w)
        if held_out_mse(bform, btheta, plan) <= START_TOLERANCE * base:
            break
    return bform, btheta


def _one_step_branches(
    form: Any, theta: np.ndarray, kinds: tuple[str, ...], V: np.ndarray, plan: FitPlan
) -> tuple[np.ndarray, np.ndarray]:
    """A lagged form's branch start by least squares on its measured lags: each direction's
    sharpness from `BRANCH_SHARPNESS` or `LEVEL_SHARPNESS` (the one whose branch alone
    best explains what the model it extends leaves of the one-step equation), then the
    weights ``W`` of all branches together by least squares on that residual.

    A friction's sign needs a steep branch; from a unit-deviation direction and small
    weights the refinement has to grow both at once (the fit is bilinear), and on the
    friction mass it did not.
    """
    Z = np.vstack([form.regressors(rec.x, rec.u) for rec in plan.records])
    R = np.vstack([rec.y - form.output(rec.x, rec.u, theta) for rec in plan.records])
    probe = add_branches(form, theta, kinds, V)[0]
    scaled = V.copy()
    for k in range(V.shape[1]):
        best = -np.inf
        rate = abs(V[:, k].sum()) <= 1e-9 * np.abs(V[:, k]).sum()  # a difference of lags
        for c in BRANCH_SHARPNESS if rate else LEVEL_SHARPNESS:
            probe_V = np.zeros_like(V)
            probe_V[:, k] = c * V[:, k]
            h = probe.activations(Z @ probe_V, False)[0][:, k]
            hh = float(h @ h)
            gain = float(np.sum((h @ R) ** 2)) / hh if hh > 0 else -np.inf
            if gain > best:
                best, scaled[:, k] = gain, c * V[:, k]
    H = probe.activations(Z @ scaled, False)[0]
    W = np.linalg.lstsq(H, R, rcond=None)[0].T  # (p, r)
    return scaled, W


def _hysteresis_start(form: Any, theta: np.ndarray, plan: FitPlan, base: float) -> tuple:
    """``form`` with a hysteresis state (`add_hysteresis`), its start and its windows.

    The drive is along the first output's change over a sample (a velocity, from
    ``plan.branch_directions``), in units where a typical swing (the drive's sum over a
    run of one sign) is 2. The loop's shape and scale are the paper's step, least
    squares on the smoothed states: for each of `HYSTERESIS_SHAPES` and
    `HYSTERESIS_SCALES`, the loop run along the estimation states, and the coupling
    ``w`` that best explains what the model it extends leaves of the state equation
    (``x[k+1] - f(x[k], u[k])``, or the derivative's difference quotient); the best pair
    starts. Its coupling, shrunk tenfold until the start's held-out error is within
    `START_TOLERANCE` of the model it extends (then `START_WEIGHTS`, as for branches).
    The windows' ``z`` starts are that loop along each estimation piece from 0, the
    held-out ones' 0 (each round re-estimates both).
    """
    p = plan.records[0].y.shape[1]
    d = plan.branch_directions[: form.n + form.m, p]
    drives = [np.hstack([rec.x, rec.u]) @ d for rec in plan.records]
    swing = np.mean(np.concatenate([_run_sums(v) for v in drives]))
    d = d * (2.0 / swing if swing > 0 else 1.0)
    left = []  # what the model it extends leaves of each piece's state equation
    for rec in plan.records:
        U, X = rec.u, rec.x
        nxt = np.diff(X, axis=0) / form.dt if form.continuous else X[1:]
        left.append(nxt - form.rate(X[:-1], U[:-1], theta))
    best = (-np.inf, 1.0, *START_SHAPE, np.zeros(form.n))
    R = np.vstack(left)
    for scale in HYSTERESIS_SCALES:
        for beta, gamma in HYSTERESIS_SHAPES:
            zs = [loop(scale * v, beta, gamma, form.continuous, form.dt)[:-1] for v in drives]
            z = np.concatenate(zs)
            if not np.all(np.abs(z) < 1e100):  # Euler's step diverging (continuous time)
                continue
            zz = float(z @ z)
            if not zz > 0:
                continue
            w = z @ R / zz  # each state's coupling
            gain = float(w @ w) * zz  # the squares it explains
            if gain > best[0]:
                best = (gain, scale, beta, gamma, w)
    _, scale, beta, gamma, w = best
    hform, htheta = add_hysteresis(form, theta, scale * d, 0.0, beta, gamma)
    records = [
        dataclasses.replace(
            rec, x=np.hstack([rec.x, hysteresis_trajectory(hform, htheta, rec.x, rec.u)[:, None]])
        )
        for rec in plan.records
    ]
    held = plan.held
    held = Windows(np.hstack([held.x0, np.zeros((len(held.x0), 1))]), held.u, held.y, held.burn)
    hplan = dataclasses.replace(plan, records=records, held=held, refined={}, fallbacks={})
    coupling = hform.coupling
    peak = max(float(np.abs(w).max()), START_WEIGHTS[0])
    for trial_w in [w * 10.0**-k for k in range(3)] + [w / peak * c for c in START_WEIGHTS]:
        trial = htheta.copy()
        trial[coupling] = trial_w
        if held_out_mse(hform, trial, hplan) <= START_TOLERANCE * base:
            break
    return hform, trial, hplan


def _run_sums(v: np.ndarray) -> np.ndarray:
    """The sums of ``|v|`` over each run of one sign (a swing's travel)."""
    cut = np.flatnonzero(np.diff(np.sign(v)) != 0) + 1
    return np.array([np.abs(part).sum() for part in np.split(v, cut) if len(part)])


def branch_kinds(s: Settings, r: int) -> tuple[str, ...]:
    """The branches' kinds: ``r`` tanh ones for ``"auto"``, else those asked for."""
    return ("tanh",) * r if s.branches == "auto" else tuple(s.branches)


def describe_branches(kinds: tuple[str, ...]) -> str:
    if len(set(kinds)) == 1:
        return f"{len(kinds)} {kinds[0]} branch" + ("es" if len(kinds) > 1 else "")
    return "branches " + ", ".join(kinds)


def _branch_bases(s: Settings, refined: dict, ridges: dict, table: dict, passed: Any, asked: Any):
    """The refined candidates that get branches (a hysteresis state, refined after the
    branched ones, extends the last): the linear one and the best other so far that passed
    the stress test and beats it, each with its own regularisation (none unless
    ``asked``)."""
    if not asked:
        return []
    linear_mse = table["linear"]["held_out_mse"] if "linear" in table else np.inf
    others = [k for k in refined if k != "linear" and passed(k)]
    others = [k for k in others if table[k]["held_out_mse"] < linear_mse]  # earned their place
    bases = (["linear"] if "linear" in refined else []) + (
        [min(others, key=lambda k: table[k]["held_out_mse"])] if others else []
    )
    return [(base, *refined[base], ridges[base]) for base in bases]


def _reason(chosen: str, errors: dict[str, float], bounded: set[str]) -> str:
    """One sentence: why the winner won, with the margin over the runner-up."""
    if len(errors) == 1:
        return "the only candidate"
    out = sorted(k for k in errors if k not in bounded)
    note = f"; {', '.join(map(repr, out))} failed the stress test" if out else ""
    others = {k: v for k, v in errors.items() if k != chosen and k in bounded}
    if not others:
        return f"the only candidate that stays bounded under the stress test{note}"
    second = min(others, key=lambda k: others[k])
    e, e2 = errors[chosen], errors[second]
    return (
        f"lowest held-out simulation MSE among bounded candidates: {e:.4g}, against "
        f"{e2:.4g} for {second!r} ({e2 / e:.3g} times the winner's){note}"
    )


def sibling(model: Any, name: str, form: Any, theta: np.ndarray) -> Any:
    """Another refined candidate of ``model``'s fit as a fitted model (same data and scaling).

    The fitted model itself for its own candidate; otherwise a new estimator of the
    same parameters holding the candidate, with the fit's scaling, names and linear
    model, and the candidate's own diagnostics.
    """
    if name == model.diagnostics_["selection"]["chosen"]:
        return model
    other = type(model)(**model.get_params())
    for key in ("dt_", "input_names_", "output_names_", "n_inputs_", "n_outputs_"):
        setattr(other, key, getattr(model, key))
    for key in ("scaling_", "linear_"):
        if hasattr(model, key):
            setattr(other, key, getattr(model, key))
    diag = {k: v for k, v in model.diagnostics_.items() if k not in ("candidates", "selection")}
    diag.update(model.diagnostics_["candidates"][name])
    other._set_fitted(form, theta, diag, model.diagnostics_["fit_seconds"])
    return other
