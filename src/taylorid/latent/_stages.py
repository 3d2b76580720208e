"""The fitting stages of `TaylorIOModel`: parameter checks, the held-out split, and the
minimisation of the simulation error by stages, with the stress test that picks the
returned s.

`TaylorIOModel.fit` reads as the pipeline (scale, split, initialise, `minimise`,
set); the schedule of windows, rounds and fallbacks is here.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from typing import Any

import numpy as np

from ..exceptions import BudgetWarning, DataError
from ..simulation._record import Record
from ..simulation._sums import WindowSums, windows_per_chunk
from ..simulation._windows import (
    Windows,
    count_windows,
    make_windows,
    refresh_initial_states,
    simulate_windows,
    window_mse,
)
from ..solvers._lm import JacobianSchedule, levenberg_marquardt_sums
from ..utils._memory import check_budget
from ..utils._progress import label, say
from ._budget import out_of_time
from ._settings import FitPlan, Settings

__all__ = [
    "ESCAPED_ROUNDS",
    "ESCAPE_FACTOR",
    "RACE_REACH",
    "ROUND",
    "ROUND_GAIN",
    "StressTest",
    "check_optimiser_budget",
    "effective_parameters",
    "held_out_mse",
    "local_growth",
    "minimise",
    "optimiser_bytes",
    "passed_stress_test",
    "refine",
    "ridge_weights",
    "robust",
    "split_records",
    "start_excerpt",
]

#: The stress test calls a candidate escaped when its states pass this many times the
#: estimation states' range: far beyond any drift of a bounded plant over the horizon,
#: yet finite, so a finite-time escape (a polynomial's blow-up) is caught before overflow.
ESCAPE_FACTOR = 1e6
#: ... and also when its linearisation about the operating point grows more than tenfold
#: over as many samples as the estimation data hold: a slow instability (a lightly damped
#: mode pushed just outside the unit circle) that short windows cannot show.
MAX_GROWTH = 10.0

#: Levenberg-Marquardt iterations between two re-estimations of the windows' initial
#: states: enough for the parameters to move, few enough that the initial states follow.
ROUND = 15
#: A stage ends when a round lowers its best held-out error by less than this share: a
#: crawl the selection cannot see (its rules compare candidates at 1 % and coarser).
ROUND_GAIN = 1e-3
#: ... and when the last `GAIN_WINDOW` rounds together lowered it by less than
#: `WINDOW_GAIN`: a noise-free record's error falls by a few tenths of a percent a round,
#: each above `ROUND_GAIN`, for as long as ``max_iter`` lets it (a 1e9 budget ran 130 s of
#: such rounds on a 2,000-sample record, at a held-out MSE of 6e-15, already rounding).
#: With the default budget a stage has at most 7 rounds, so the window judges only its
#: last two or three.
GAIN_WINDOW = 5
WINDOW_GAIN = 0.02
#: The refinement ends when this many rounds in a row end on a model that fails the stress
#: test (`StressTest`): the iterates have left the bounded models, `robust` passes over
#: them, and the rounds and stages that follow start from them. Runs of two and of three
#: were seen to recover: the friction-mass class test; Bouc-Wen's branched cubic, two with
#: two BLAS threads, three with one (CI's setting, where a limit of 3 cut it and tripled
#: the benchmark's error). Bouc-Wen's cubic escaped in all 14 rounds of its two stages
#: under both (15 s of a 55 s fit on models never returned), and no stage after a run of
#: escapes recovered. Two rounds of margin over the longest recovery seen.
ESCAPED_ROUNDS = 5
#: A candidate goes on to its next stage only if its held-out free run after this one is
#: within this factor of the error it must beat to win (the best refined so far; half its
#: base's for a hysteresis state, which must halve it). The largest gain a later stage
#: made, over the five benchmarks and seven class records, was 4.8 (EMPS, the branched
#: cubic, 2.7e-4 to 5.7e-5; a hysteresis state's, 1.3); of the candidates that went on to
#: beat their target, the farthest from it after the short stage was at 2.6 (Bouc-Wen's
#: branched linear model). So a candidate more than 5 times off cannot win.
RACE_REACH = 5.0
#: The fewest samples a record may have: two estimation pieces and two held-out blocks of
#: at least ``MIN_BLOCK // 2`` samples each.
MIN_RECORD = 40
MIN_BLOCK = 10
#: Two held-out blocks need at least this many samples each; a shorter record holds out
#: its tail alone: half of ``validation_fraction`` would leave a few dozen samples to
#: judge a model by, most of them spent estimating each window's state, and cut the
#: little estimation data in two.
MIN_HELD_BLOCK = 100
#: The start of a long record (the subspace projections of the order and horizon search,
#: the least squares on smoothed states) reads its first 200,000 estimation samples; the
#: smoother and the simulation-error stages read every sample. The projections' memory and
#: time grow with the samples (5 GiB and 38 s for 10^6 samples at the horizons tried), a
#: linear start's error falls as one over their square root: what the refinement corrects
#: is the start's bias, which more samples do not remove. No benchmark record is so long.
START_SAMPLES = 200_000
#: The short stage of a long record reads at most this many window samples, its windows
#: spread evenly over the estimation pieces (`make_windows` with ``most``), and at least
#: this many per parameter and output; the long stage, the stress test and every held-out
#: judgement read the whole record. The short stage brings a start near the optimum
#: that the long stage then refines on every sample: a subset that covers the record's
#: operating points carries its information (the parameters' uncertainty falls as one
#: over the square root of the samples), at a cost proportional to the samples read. A
#: Duffing map's fit with its short stage cut to a fifth scores the same later error to
#: four digits (the class test); 10^6 samples fit in 188 s instead of 312. A plan of
#: one stage reads every window: the order search's quick refinement, whose halving
#: decides the order, on a subset did not halve Wiener-Hammerstein's 4-state error at 5
#: states, and 4 states scored 7.7 mV against 0.33.
SHORT_STAGE_SAMPLES = 32_768
SHORT_SAMPLES_PER_PARAMETER = 64


def _stage_summary(length: int, burn: int, win: WindowSums, rounds: list[dict[str, Any]]) -> dict:
    times = [r["seconds_per_iteration"] for r in rounds if r["seconds_per_iteration"]]
    return {
        "window": length,
        "burn": burn,
        "windows": win.n_windows,
        "chunks": win.n_chunks,
        "rounds": len(rounds),
        "iterations": sum(r["iterations"] for r in rounds),
        "jacobians": sum(r["jacobians"] for r in rounds),
        "cost_first": rounds[0]["cost_first"],
        "cost_last": rounds[-1]["cost_last"],
        "held_out_best": min(r["held_out_best"] for r in rounds),
        "seconds_per_iteration": float(np.median(times)) if times else None,
        "stopped": rounds[-1]["stopped"],
    }


def split_records(scaled: list, fraction: float) -> tuple[list, list]:
    """Estimation pieces and held-out blocks: each record's tail and one interior block.

    ``fraction`` of every record is held out, in two blocks of half that each (when
    each has at least `MIN_HELD_BLOCK` samples; else the tail alone): the tail, and a
    block in the middle of what is left, so that the held-out error
    is judged on two stretches of the record (a drift, a change of operating
    point or a quiet stretch at the end does not decide alone). The estimation
    data are the two pieces around the interior block. Each entry is a `Record` of the
    piece, with its ``span`` in the record and its ``source``, the record's index.
    """
    est, held = [], []
    f = float(fraction)
    for r, rec in enumerate(scaled):
        U, Y = rec.u, rec.y
        K = len(Y)
        if K < MIN_RECORD:
            raise DataError(
                f"Record {r} has {K} samples: too short to fit and hold out data "
                f"(need at least {MIN_RECORD})."
            )
        h = round(K * f / 2)
        if h < MIN_HELD_BLOCK:  # too short for two blocks worth judging by: the tail alone
            cut = K - max(round(K * f), MIN_BLOCK)
            est.append(_piece(U, Y, slice(0, cut), r))
            held.append(_piece(U, Y, slice(cut, K), r))
            continue
        a = (K - 2 * h) // 2  # the interior block starts here: two equal estimation pieces
        est += [_piece(U, Y, sl, r) for sl in (slice(0, a), slice(a + h, K - h))]
        held += [_piece(U, Y, sl, r) for sl in (slice(a, a + h), slice(K - h, K))]
    return est, held


def _piece(U: np.ndarray, Y: np.ndarray, sl: slice, r: int) -> Record:
    return Record(u=U[sl], y=Y[sl], span=sl, source=r)


def start_excerpt(est: list, most: int | None = None) -> list:
    """The estimation pieces a long record's linear-algebra start reads: at most ``most``
    samples in all, each piece cut to its first ``L`` samples, ``L`` the largest length
    that keeps the total within ``most`` (short pieces stay whole, so none becomes too
    short for the horizons). See `START_SAMPLES`."""
    most = START_SAMPLES if most is None else int(most)
    lengths = sorted(e.n_samples for e in est)
    if sum(lengths) <= most:
        return est
    cap, left = 0, most
    for i, k in enumerate(lengths):  # water-filling: the longest pieces share what is left
        share = left // (len(lengths) - i)
        if k > share:
            cap = share
            break
        left -= k
    return [
        dataclasses.replace(
            e, u=e.u[:cap], y=e.y[:cap], span=slice(e.span.start, e.span.start + min(cap, len(e.y)))
        )
        for e in est
    ]


def optimiser_bytes(windows: int, length: int, n: int, m: int, p: int, n_params: int) -> float:
    """Bytes of a stage's largest arrays: the windows' inputs and outputs, held whole;
    one chunk's output Jacobian (b, W, p, P) with its flattened copy and its state
    sensitivities with their RK4 temporaries (b, n, P, about six), the chunk cut to
    `CHUNK_BYTES` (`WindowSums`); and the Gauss-Newton matrix with its eigenvectors and
    scaled copy (three P x P). Beyond one chunk the record's length adds its windows'
    data only."""
    b = min(windows, windows_per_chunk(length, p, n_params))
    data = windows * (length * (m + p) + n)
    return 8.0 * (data + n_params * (b * (2 * length * p + 6 * n) + 3 * n_params))


def check_optimiser_budget(
    windows: int, length: int, n: int, m: int, p: int, n_params: int
) -> None:
    """Refuse a simulation-error stage whose arrays would not fit, before allocating them."""
    check_budget(
        optimiser_bytes(windows, length, n, m, p, n_params),
        f"The simulation-error fit ({windows} windows of {length} samples, {p} output(s), "
        f"{n_params} parameters)",
        "use fewer states (n_states=), lower degrees, fewer inputs, shorter windows "
        "(window=) or less data",
    )


#: The cost model of one Levenberg-Marquardt iteration, fitted to this machine's stages
#: (2 to 4 states, 1 to 3 outputs, 64 to 182 parameters, 2,000 to 8,000 samples: 0.01 to
#: 0.04 s): a fixed part and the Jacobian and Gauss-Newton sums (samples x outputs x
#: parameters squared). Its purpose is the order of magnitude, for `warn_slow_stage`.
ITERATION_SECONDS, SUM_SECONDS = 0.01, 1.2e-10
#: A stage estimated to take longer than this (its iterations at the cost model) is
#: announced before it starts, with what it costs and what makes it cheaper.
SLOW_STAGE_SECONDS = 120.0
#: The iterations a stage is estimated at: the default ``max_iter``; larger budgets are
#: cut short by the convergence rules (`ROUND_GAIN`, `WINDOW_GAIN`), not spent.
TYPICAL_ITERATIONS = 100


def stage_seconds(samples: int, p: int, n_params: int, iterations: int) -> float:
    """Estimated seconds of ``iterations`` iterations over ``samples`` window samples."""
    per = ITERATION_SECONDS + SUM_SECONDS * samples * p * float(n_params) ** 2
    return per * iterations


def warn_slow_stage(s: Settings, form: Any, samples: int, diag: dict[str, Any]) -> None:
    """Warn (`BudgetWarning`) when a candidate's first stage is estimated past
    `SLOW_STAGE_SECONDS`; ``diag`` keeps every estimate."""
    iterations = min(int(s.max_iter), TYPICAL_ITERATIONS)
    est = stage_seconds(samples, form.p, form.n_params, iterations)
    diag.setdefault("estimated_stage_seconds", []).append(round(est, 3))
    if est > SLOW_STAGE_SECONDS:
        warnings.warn(
            f"A simulation-error stage of the {form.n}-state candidate is estimated at about "
            f"{est / 60:.0f} min ({samples} window samples, {form.p} output(s), "
            f"{form.n_params} parameters, {iterations} iterations); fewer states (n_states, "
            f"max_order), lower degrees or fewer outputs make it shorter.",
            BudgetWarning,
            stacklevel=2,
        )


def minimise(
    s: Settings,
    form: Any,
    theta: np.ndarray,
    prep: FitPlan,
    diag: dict[str, Any],
    ridge: tuple[float, np.ndarray] | None = None,
    race: float | None = None,
) -> np.ndarray:
    """Levenberg-Marquardt by stages (short, then long windows), in rounds.

    Each round first re-estimates every window's initial state from its own
    burn-in samples with the current model (held-out windows too), then runs
    up to ``ROUND`` iterations; a stage ends when a round would repeat the last one (it
    returned its start, no iterate having improved the held-out error, and the windows'
    states re-estimated from it are the same to the bit), when a round lowers the best
    held-out error by less than `ROUND_GAIN`, or when its iterations are spent; the
    refinement ends, later stages and all, when `ESCAPED_ROUNDS` rounds in a row end on
    models that fail the stress test. The fallbacks `robust` ranks are the start, each
    round's end, and, where a round's end fails the stress test, that round's last iterate
    that passes it (`last_bounded`).
    ``ridge = (alpha, w)`` adds ``alpha * sum((w * theta)^2)`` to the mean squared
    error (Tikhonov toward zero, ``w`` the scale of each parameter's term). ``diag``
    gets the stages, the stress test, the held-out MSE and the effective number of
    parameters. ``race``: the held-out MSE the candidate must beat to win; after each
    stage but the last, the candidate goes on only if its held-out free run is within
    `RACE_REACH` of it (``diag["race"]``).
    """
    bound = prep.bound
    lengths = [rec.n_samples for rec in prep.records]
    for i, (length, burn) in enumerate(prep.stages if s.max_iter > 0 else []):
        B = count_windows(lengths, length, burn, stage_samples(i, form, prep)) + len(prep.held.x0)
        check_optimiser_budget(B, length, form.n, form.m, form.p, form.n_params)
    if s.max_iter > 0 and prep.stages:
        length, burn = prep.stages[0]
        B = count_windows(lengths, length, burn, stage_samples(0, form, prep))
        warn_slow_stage(s, form, B * length, diag)
    stages = []
    start_held = prep.held  # every candidate is judged from the same smoothed start states
    candidates = [theta]  # the start, then each round's best (and last bounded): fallbacks
    stress = None if s.stress_factor is None else StressTest(s, form, prep)
    win = None
    for length, burn in prep.stages if s.max_iter > 0 else []:
        if out_of_time(_budget_step(len(stages) + 1, 0)):
            break
        most = stage_samples(len(stages), form, prep)
        cut = make_windows(prep.records, length, burn, most)
        # a subset of the record's windows (a chunk's work or a few) runs in the client
        subset = len(cut.x0) < count_windows(lengths, length, burn)
        win = WindowSums(form, cut, bound, None if subset else s.client)
        held = prep.held
        budget, best_val, rounds, escaped = int(s.max_iter), np.inf, [], 0
        bests: list[float] = []  # each round's best held-out error, for the window rule
        returned = None  # the states a round started from, when it returned its start
        schedule = JacobianSchedule()  # when trials carry the Jacobian, learnt by the rounds
        while budget > 0:
            if out_of_time(_budget_step(len(stages) + 1, len(rounds))):
                break  # the stage keeps the rounds it has: at least one
            win.refresh(theta)
            held = refresh_initial_states(form, theta, held, bound)
            starts = (win.states(), held.x0)
            if returned is not None and _same_states(returned, starts):
                break  # the same parameters from the same states: the round would repeat

            def held_cost(th: np.ndarray, held: Windows = held) -> float:
                return window_mse(form, th, held, bound)

            theta, trace = levenberg_marquardt_sums(
                win,
                theta,
                held_out=held_cost,
                max_iter=min(ROUND, budget),
                patience=int(s.patience),
                ridge=ridge_weights(ridge, win.n_residuals),
                stops_early=True,
                schedule=schedule,
                n_residuals=win.n_residuals,
            )
            rounds.append(trace.as_dict())
            candidates.append(theta)
            budget -= max(len(trace.cost) - 1, 1)
            returned = starts if trace.best_iteration == 0 else None
            val = min(trace.held_out)
            if val >= best_val * (1 - ROUND_GAIN):
                break
            best_val = val
            bests.append(val)
            if len(bests) > GAIN_WINDOW and bests[-1] >= bests[-1 - GAIN_WINDOW] * (
                1 - WINDOW_GAIN
            ):
                rounds[-1]["stopped"] = (
                    f"{GAIN_WINDOW} rounds lowered the held-out error by less than "
                    f"{WINDOW_GAIN:.0%} together"
                )
                break
            fails = stress is not None and not stress(theta)  # cached: robust reuses it
            escaped = escaped + 1 if fails and budget > 0 else 0
            if fails:  # the round's last iterate that stays bounded is a fallback too
                path = trace.iterates[: trace.best_iteration + 1]
                last = last_bounded(path, stress)
                if last is not None:
                    candidates.append(path[last])
            if escaped >= ESCAPED_ROUNDS:
                rounds[-1]["stopped"] = f"{escaped} rounds in a row escaped in the stress test"
                break
        stages.append(_stage_summary(length, burn, win, rounds))
        say("stage", stage=len(stages), stages=len(prep.stages), window=int(length),
            iterations=stages[-1]["iterations"], held_out=float(best_val))  # fmt: skip
        prep.held = held
        if escaped >= ESCAPED_ROUNDS:
            break  # the later stages would start from an escaped model
        if race is not None and len(stages) < len(prep.stages) and prep.score is not None:
            e = float(prep.score(form, theta))  # as the selection judges it, free run
            went_on = bool(e < RACE_REACH * race)
            diag["race"] = {"after_stage": len(stages), "held_out_mse": e,
                            "target": float(race), "went_on": went_on}  # fmt: skip
            if not went_on:
                break  # out of reach: the later stages could not make it win
    diag["stages"] = stages
    prep.held = start_held
    theta = robust(form, candidates, prep, diag, stress)  # its held-out MSE too, in diag
    if win is not None:
        diag["effective_parameters"] = effective_parameters(theta, win, ridge)
    diag["ridge"] = None if ridge is None else float(ridge[0])
    return theta


def stage_samples(stage: int, form: Any, prep: FitPlan) -> int | None:
    """The most window samples stage ``stage`` reads (`SHORT_STAGE_SAMPLES` for the short
    one, at least `SHORT_SAMPLES_PER_PARAMETER` per parameter and output); None: all."""
    if stage > 0 or len(prep.stages) < 2:
        return None
    return max(SHORT_STAGE_SAMPLES, SHORT_SAMPLES_PER_PARAMETER * form.n_params // form.p)


def _budget_step(stage: int, rounds: int) -> str:
    """A stage's rounds as a skipped step of the time budget."""
    who = label("candidate") or "the order search"
    return f"{who}: stage {stage}" + (f" after {rounds} rounds" if rounds else "")


def last_bounded(path: list[np.ndarray], stress: Any) -> int | None:
    """The index of the last iterate of ``path`` (a round's, from its start to the one it
    returned, which failed ``stress``) that passes the stress test, latest first; None
    where the round's start fails too (the rounds before have left the bounded models),
    or is the only one that passes. Near the edge of the bounded models an optimiser's
    path crosses it back and forth (Bouc-Wen's branched cubic: bounded at the start and
    at its 5th and 8th iterates of 15), so every iterate is tried, not a bisection."""
    if len(path) < 3 or not stress(path[0]):
        return None
    return next((i for i in range(len(path) - 2, 0, -1) if stress(path[i])), None)


def _same_states(a: tuple, b: tuple) -> bool:
    """Whether two rounds start from the same windows' states, bit for bit (unknown, so
    not, where the windows are on a cluster)."""
    return a[0] is not None and b[0] is not None and all(map(np.array_equal, a, b))


def refine(
    s: Settings,
    form: Any,
    theta: np.ndarray,
    prep: FitPlan,
    ridge: tuple[float, np.ndarray] | None = None,
    race: float | None = None,
) -> tuple[np.ndarray, dict[str, Any]]:
    """One candidate refined (`minimise`, in the ``race`` to beat that held-out MSE): its
    parameters and its diagnostics, with its size and the seconds it took."""
    own: dict[str, Any] = {}
    t0 = time.perf_counter()
    theta = minimise(s, form, theta, prep, own, ridge, race)
    own["n_parameters"] = int(form.n_params)
    own["seconds"] = time.perf_counter() - t0
    return theta, own


def passed_stress_test(diag: dict[str, Any]) -> bool:
    """Whether a refined candidate (its diagnostics from `refine`) passed the stress test;
    one that was not tested (``stress_factor=None``) counts as passed."""
    return bool((diag["stress_test"] or {}).get("passed", True))


def ridge_weights(ridge: tuple[float, np.ndarray] | None, n_residuals: int) -> np.ndarray | None:
    """Per-parameter weights of ``|r|^2 + |p theta|^2`` for a stage's residual count."""
    if ridge is None:
        return None
    alpha, w = ridge
    return np.sqrt(alpha * n_residuals) * w


def effective_parameters(
    theta: np.ndarray, win: WindowSums, ridge: tuple[float, np.ndarray] | None
) -> float:
    """Degrees of freedom ``trace((J'J + P)^+ J'J)`` at ``theta`` on the last stage's windows.

    Without regularisation, the numerical rank of the Jacobian (parameters the data
    determine); with it, each direction counted by how much the data outweigh the
    penalty: what an information criterion should count.
    """
    H = win(theta, True)[1]
    d = np.sqrt(np.maximum(np.diag(H), 1e-300))
    Hs = H / np.outer(d, d)
    p = ridge_weights(ridge, win.n_residuals)
    Ps = np.zeros(len(d)) if p is None else p**2 / d**2
    return float(np.trace(np.linalg.pinv(Hs + np.diag(Ps), rcond=1e-10, hermitian=True) @ Hs))


class StressTest:
    """Whether a candidate stays bounded: `local_growth` about the operating point within
    `MAX_GROWTH`, then free runs of each whole estimation piece (see `robust`). Each
    parameter vector is judged once (the stages ask at their rounds' ends and, where one
    fails, of that round's iterates (`last_bounded`); `robust` again when it ranks them)."""

    def __init__(self, s: Settings, form: Any, prep: FitPlan) -> None:
        self.form, self.prep, self.factor = form, prep, float(s.stress_factor)
        self.horizon = max(rec.n_samples for rec in prep.records)
        self.limit = ESCAPE_FACTOR * max(float(np.abs(rec.x).max()) for rec in prep.records)
        self.n_samples = sum(rec.n_samples for rec in prep.records)
        self.centre = np.mean(np.vstack([rec.x for rec in prep.records]), axis=0)
        self._seen: dict[bytes, bool] = {}

    def __call__(self, th: np.ndarray) -> bool:
        key = np.ascontiguousarray(th).tobytes()
        if key not in self._seen:
            grows = local_growth(self.form, th, self.centre, self.n_samples) > MAX_GROWTH
            self._seen[key] = not grows and self._bounded(th)
        return self._seen[key]

    def _bounded(self, th: np.ndarray) -> bool:
        form, prep, c = self.form, self.prep, self.factor
        for rec in prep.records:  # each whole piece, from its smoothed first state
            U, Y, X = rec.u, rec.y, rec.x
            starts = [(X[0], c * U)]
            if prep.initial_state is not None:  # and, unstressed, as a user's record starts
                w = min(max(prep.stages[0][1], form.n), len(Y) // 2)
                starts.append((prep.initial_state(form, th, U, Y, w), U))
            for x0, u in starts:
                _, _, Xs = simulate_windows(form, th, x0[None], u[None], states=True)
                if not (np.all(np.isfinite(Xs)) and np.abs(Xs).max() <= self.limit):
                    return False
        return True


def robust(
    form: Any,
    candidates: list[np.ndarray],
    prep: FitPlan,
    diag: dict[str, Any],
    stress: StressTest | None,
) -> np.ndarray:
    """The candidate with the lowest held-out error among those that stay bounded.

    A polynomial model can be accurate on its data and still run away just
    outside it: a finite escape, to infinity within a few hundred samples.
    The candidates (the start, then each round's best, and the last bounded iterate of a
    round whose best escaped) are ranked by their
    held-out error (`held_out_mse`, each candidate estimating its own initial
    states); in that order each is stress-tested (``stress``, a `StressTest`; None
    where the fit has none, ``stress_factor=None``) until one passes. The test
    simulates each estimation piece whole, from its first smoothed state, with
    the input times ``stress_factor``, and again with the input as measured from
    the state its first samples give (`window_state`, as a user's record starts):
    an escape that takes longer than a window, or starts from a state estimated
    from a few samples, shows there. A candidate fails if its states become
    non-finite or pass a million times the data's state range, or if it is
    unstable about the operating point (`local_growth`). Over that horizon slow drift (a
    plant with an integrator, under a changed input) stays bounded and passes.
    Only the candidates still in the running are simulated. ``diag`` gets the
    test's record and the returned candidate's held-out MSE.
    """
    scores: list[float] = []
    for i, th in enumerate(candidates):  # a round that returned its start repeats it
        same = i > 0 and np.array_equal(th, candidates[i - 1])
        scores.append(scores[-1] if same else held_out_mse(form, th, prep))
    order = sorted(range(len(candidates)), key=lambda i: (scores[i], -i))
    if stress is None:
        diag["stress_test"], diag["held_out_mse"] = None, scores[order[0]]
        return candidates[order[0]]
    c = stress.factor
    for rank, i in enumerate(order):
        if stress(candidates[i]):
            diag["stress_test"] = {
                "factor": c,
                "horizon": int(stress.horizon),
                "passed": True,
                "rejected": rank,
                "chosen_round": int(i),
                "held_out_mse": [float(v) for v in scores],
            }
            diag["held_out_mse"] = scores[i]
            return candidates[i]
    diag["stress_test"] = {"factor": c, "passed": False, "rejected": len(candidates)}
    diag["held_out_mse"] = scores[order[0]]
    warnings.warn(
        f"No candidate model stays bounded with the estimation input scaled by {c}; "
        "returning the one with the lowest held-out error. Its free run may diverge.",
        UserWarning,
        stacklevel=4,
    )
    return candidates[order[0]]


def local_growth(form: Any, theta: np.ndarray, x: np.ndarray, n_samples: int) -> float:
    """How much the linearisation about ``x`` (input at its mean) grows over ``n_samples``.

    The spectral radius of ``f_x`` (discrete) or ``exp(dt max Re eig f_x)``
    (continuous, per sample) to the power ``n_samples``: above `MAX_GROWTH`, a
    model that is unstable about its operating point, whose free run on a record as
    long as the estimation data would run away, however well it fits short windows.
    A hysteresis state (`HystereticStructure`) is left out: at rest it holds its value
    (eigenvalue 1, or 0 in continuous time) whatever its loops; the free runs of the
    stress test judge it.
    """
    fx = form.jacobians(x[None], np.zeros((1, form.m)), theta)[0][0]
    if form.has_hysteresis:  # a hysteresis holds its value at rest (its memory):
        fx = fx[:-1, :-1]  # neutral there by design, dissipative only when driven
    eig = np.linalg.eigvals(fx)
    if not np.all(np.isfinite(eig)):
        return np.inf
    if form.continuous:
        rate = float(np.max(eig.real)) * form.dt
    else:
        rate = float(np.log(max(np.max(np.abs(eig)), 1e-300)))
    return float(np.exp(min(rate * n_samples, 700.0)))


def held_out_mse(form: Any, theta: np.ndarray, prep: FitPlan) -> float:
    """Held-out simulation MSE as a user runs the model on a new record: the plan's
    ``score`` (each record free-run whole from the state its first samples give, the
    lagged form's from its measured lags, scored on its held-out blocks).

    Without a ``score``, each window's state is re-estimated by the model itself from
    its burn-in (`refresh_initial_states`, from the plan's smoothed states).
    """
    if prep.score is not None:
        return prep.score(form, theta)
    held = refresh_initial_states(form, theta, prep.held, prep.bound)
    return window_mse(form, theta, held, prep.bound)
