"""Pruning: the Taylor terms and branches a refined input-output model can do without.

A cubic in five latent states and one input has 56 monomials per equation; on a short
record most of their coefficients are fitted noise, and on a long one many are
negligible. After selection, the winner is pruned by Optimal Brain Surgeon (Hassibi and
Stork, 1993) on the simulation error's Gauss-Newton matrix ``H = J'J`` (plus the
Tikhonov penalty, where there is one): removing a group ``R`` of parameters and moving
the others to compensate raises the cost, to second order, by

    theta_R' [(H^-1)_RR]^-1 theta_R

and moves the rest by ``-H^-1[:, R] [(H^-1)_RR]^-1 theta_R``. The groups are the
nonlinear Taylor coefficients one by one (degree 2 and up; the constants and the linear
part ``[A B; C D]`` stay, the backbone every candidate shares) and each branch's weights
(the branch then goes whole). The cheapest group goes first, ``H^-1`` is updated (a
rank-``|R|`` downdate), and so on while the predicted rise stays within `PRUNE_COST` of
the cost. The pruned terms are fixed at zero (the structures' ``free`` masks; a model
file marks them fixed), the pruned model is refined again on the last stage's windows
from the compensated parameters, and it replaces the winner only if it passes the
stress test and its held-out error is within `PRUNE_TOLERANCE` of the winner's and not
above the linear model's: pruning never trades accuracy on held-out data for fewer
terms.

The prediction is of the cost after the others are re-optimised, which the refinement
realises and the one compensating step need not: on Silverbox's winner, 16 terms
predicted to cost 0.6 % made the compensated start's window cost 4.7 times larger, and
the refined pruned model (17 terms removed) has a lower held-out error than the winner.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np
import scipy.linalg

from ..simulation._sums import WindowSums
from ..simulation._windows import make_windows
from ..utils._progress import labelled, say
from ._budget import out_of_time
from ._select import describe_branches
from ._settings import Settings
from ._stages import passed_stress_test, refine, ridge_weights

__all__ = [
    "PRUNE_COST",
    "PRUNE_TOLERANCE",
    "drop_parameters",
    "gauss_newton",
    "prunable_groups",
    "prune_choice",
    "surgeon",
]

#: The pruned terms together may raise the last stage's estimation cost by this share of
#: it, as the quadratic model predicts: negligible against the model's own error, whatever
#: that error is (a relative budget needs no noise level).
PRUNE_COST = 0.01
#: ... and the pruned model, refined again, replaces the winner only if its held-out error
#: is at most this share above the winner's.
PRUNE_TOLERANCE = 0.01
#: Levenberg's damping of the scaled Gauss-Newton matrix (unit diagonal) in the surgeon's
#: inverse, so that it exists where the data fix no direction (a latent model's similarity
#: transforms); small, as the prediction is of the re-optimised cost (module docstring).
DAMPING = 1e-6


def _n_base(form: Any) -> int:
    """How many entries of ``theta`` are the Taylor coefficients (free entries of the
    coefficient matrices), before any branch or hysteresis parameter."""
    return sum(len(rows) for _, rows, _ in form.taylor_blocks())


def _degrees(lib: Any) -> np.ndarray:
    """Each basis column's degree; 0 for the extra terms after the monomials (named terms
    a user asked for stay, as the linear part does)."""
    deg = lib.powers_.sum(axis=1)
    return np.r_[deg, np.zeros(lib.n_output_features_ - len(deg), dtype=deg.dtype)]


def prunable_groups(form: Any) -> list[np.ndarray]:
    """Index groups of ``theta`` that pruning may remove: each free Taylor coefficient of
    degree 2 or more alone (a monomial's; not an extra term's), then each branch's
    weights ``W[:, k]`` together (`Structure.branch_groups`).

    A branch is removed by zeroing its weights, which the model is linear in: its
    direction and offset then do nothing, and go too (`drop_parameters`). Zeroing the
    direction instead would be no second-order step: a saturated branch (a near-sign)
    is flat in its direction, so the quadratic model calls any move along it free."""
    deg = np.concatenate([_degrees(lib)[cols] for lib, _, cols in form.taylor_blocks()])
    return [np.array([i]) for i in np.flatnonzero(deg >= 2)] + form.branch_groups()


def surgeon(
    H: np.ndarray, theta: np.ndarray, groups: list[np.ndarray], budget: float
) -> tuple[list[int], np.ndarray, float]:
    """Optimal Brain Surgeon: which ``groups`` to remove, the compensated ``theta``, and
    the predicted rise of the cost ``(theta - theta*)' H (theta - theta*)`` (``H`` the
    cost's Gauss-Newton matrix, ``theta`` its minimiser).

    Greedy, cheapest group first, while the total predicted rise stays within ``budget``.
    For a quadratic cost each step is exact: the rise and the compensated parameters are
    those of the least squares refitted without the group.
    """
    P = len(theta)
    d = np.sqrt(np.maximum(np.diag(H), 1e-300))
    Hs = H / np.outer(d, d) + DAMPING * np.eye(P)
    Hinv = scipy.linalg.cho_solve(scipy.linalg.cho_factor(Hs), np.eye(P))
    ts = theta * d
    alive = list(range(len(groups)))
    removed: list[int] = []
    spent = 0.0
    while alive:
        costs = []
        for k in alive:
            R = groups[k]
            if len(R) == 1:
                costs.append(ts[R[0]] ** 2 / Hinv[R[0], R[0]])
            else:
                M = Hinv[np.ix_(R, R)]
                costs.append(float(ts[R] @ np.linalg.solve(M, ts[R])))
        j = int(np.argmin(costs))
        if spent + costs[j] > budget:
            break
        k = alive.pop(j)
        R = groups[k]
        A = Hinv[:, R]
        M = Hinv[np.ix_(R, R)]
        ts = ts - A @ np.linalg.solve(M, ts[R])
        ts[R] = 0.0
        Hinv = Hinv - A @ np.linalg.solve(M, A.T)
        spent += costs[j]
        removed.append(k)
    for k in removed:  # exactly zero: later downdates leave rounding on earlier groups
        ts[groups[k]] = 0.0
    return removed, ts / d, spent


def drop_parameters(
    form: Any, theta: np.ndarray, drop: np.ndarray
) -> tuple[Any, np.ndarray, np.ndarray]:
    """``form`` without the parameters ``drop`` (indices of `prunable_groups`): Taylor
    coefficients fixed at zero, and each branch whose weights are dropped removed whole
    (its weights, direction and offset); the rest of ``theta``, which is
    ``theta[keep]``; and ``keep``."""
    drop = np.asarray(drop, dtype=int)
    base = _n_base(form)
    coef = drop[drop < base]
    keep = np.ones(len(theta), dtype=bool)
    keep[coef] = False
    gone = {int(k) for k in drop[drop >= base]}
    groups = form.branch_groups()
    dropped = [k for k, g in enumerate(groups) if int(g[0]) in gone]  # W[0, k]
    zeroed = form.with_taylor_zeroed(theta, coef)
    if not dropped:
        return zeroed, theta[keep], keep
    rest = theta[keep]
    W, V, _ = form.branches(theta)
    r = len(groups)
    rows, over = W.shape[0], V.shape[0]
    for k in dropped:  # where the branch's weights, direction and offset were in theta
        keep[groups[k]] = False
        keep[base + rows * r + np.arange(over) * r + k] = False
        keep[base + (rows + over) * r + k] = False
    pruned, out = zeroed.without_branches(rest, dropped)
    return pruned, out, keep


def _renamed(name: str, form: Any, pform: Any) -> str:
    """``name`` with its branches counted as the pruned form has them (a removed branch is
    not in the model's name)."""
    kinds = tuple(getattr(form, "branch_kinds", ()) or ())
    left = tuple(getattr(pform, "branch_kinds", ()) or ())
    if not kinds or kinds == left:
        return name
    said = describe_branches(kinds)
    return name.replace(f" + {said}", f" + {describe_branches(left)}" if left else "")


def gauss_newton(
    form: Any, theta: np.ndarray, plan: Any, client: Any = None
) -> tuple[float, np.ndarray, int]:
    """The cost ``r'r`` and Gauss-Newton matrix ``J'J`` at ``theta`` on the last stage's
    estimation windows (each window's initial state re-estimated first), and how many
    residuals they hold."""
    length, burn = plan.stages[-1]
    win = WindowSums(form, make_windows(plan.records, length, burn), plan.bound, client)
    win.refresh(theta)
    rr, H, _ = win(theta, True)
    return rr, H, win.n_residuals


def prune_choice(s: Settings, choice: Any, diag: dict[str, Any]) -> Any:
    """The selection's winner pruned (`surgeon`), if held-out data let it be; ``choice``
    with each pruned candidate tried added, and chosen where one won.

    The surgeon's terms are removed and the model refined again (`refine`, on the last
    stage's windows). ``diag["pruning"]`` says what was tried: the groups, how many
    were removed, the parameters and held-out errors, why the pruned model was kept or
    not, and the seconds it took. (Retrying with the cheaper half of the terms, where
    held-out data refused them all, won on none of the four benchmarks and cost EMPS
    and Bouc-Wen a refinement each.)
    """
    t0 = time.perf_counter()
    record: dict[str, Any] = {"candidate": choice.name}
    diag["pruning"] = record
    out = _prune(s, choice, diag, record)
    record["seconds"] = time.perf_counter() - t0
    if "parameters" in record:  # a pruned model was refined and judged
        before, after = record["parameters"]
        with labelled(candidate=record["candidate"]):
            say("pruning", parameters=f"{before} to {after} parameters", kept=record["kept"])
    return out


def _prune(s: Settings, choice: Any, diag: dict[str, Any], record: dict[str, Any]) -> Any:
    name, form, theta = choice.name, choice.form, choice.theta
    groups = prunable_groups(form) if s.prune and s.max_iter > 0 else []
    record["groups"] = len(groups)
    if groups and out_of_time(f"pruning {name!r}"):
        record["kept"] = False
        record["reason"] = "the time budget was spent"
        return choice
    if not groups:
        record["kept"] = False
        record["reason"] = "nothing to prune" if s.prune else "prune=False"
        return choice
    plan, ridge = choice.plans[name], choice.ridges[name]
    rr, H, n_res = gauss_newton(form, theta, plan, s.client)
    pen = ridge_weights(ridge, n_res)
    cost = rr + (0.0 if pen is None else float(np.sum((pen * theta) ** 2)))
    if pen is not None:
        H = H + np.diag(pen**2)
    removed, compensated, rise = surgeon(H, theta, groups, PRUNE_COST * cost)
    record["predicted_rise"] = rise / cost if cost > 0 else 0.0
    if not removed:
        record["kept"] = False
        record["reason"] = f"no term's removal costs less than {PRUNE_COST:g} of the error"
        return choice
    drop = np.concatenate([groups[k] for k in removed])
    choice, attempt = _attempt(s, choice, diag, drop, compensated, ridge)
    record.update(attempt, removed=len(removed))
    return choice


def _attempt(
    s: Settings, choice: Any, diag: dict[str, Any], drop: np.ndarray, start: np.ndarray, ridge: Any
) -> tuple[Any, dict[str, Any]]:
    """``choice``'s winner without the parameters ``drop``, from ``start`` (the surgeon's
    compensated parameters), refined and judged against the winner on held-out data."""
    name, form, plan = choice.name, choice.form, choice.plans[choice.name]
    pform, ptheta, keep = drop_parameters(form, start, drop)
    pridge = None if ridge is None else (ridge[0], ridge[1][keep])
    warm = dataclasses.replace(s, max_iter=max(s.max_iter // 2, 1))
    pplan = dataclasses.replace(plan, stages=plan.stages[-1:])
    pname = f"{_renamed(name, form, pform)}, pruned to {pform.n_params} parameters"
    with labelled(candidate=pname):
        ptheta, pdiag = refine(warm, pform, ptheta, pplan, pridge)
    table, sel = diag["candidates"], diag["selection"]
    table[pname] = pdiag
    sel["held_out_mse"][pname] = e = pdiag["held_out_mse"]
    e_win = table[name]["held_out_mse"]
    e_lin = table["linear"]["held_out_mse"] if "linear" in table else np.inf
    bounded = passed_stress_test(pdiag)
    if bounded:
        sel["bounded"] = sorted({*sel["bounded"], pname})
    kept = bool(bounded and e <= (1 + PRUNE_TOLERANCE) * e_win and e <= e_lin)
    attempt = {"name": pname, "parameters": (int(form.n_params), int(pform.n_params)),
               "held_out_mse": (float(e_win), float(e)), "kept": kept}  # fmt: skip
    choice = dataclasses.replace(choice, refined={**choice.refined, pname: (pform, ptheta)})
    if not kept:
        why = (
            "failed the stress test" if not bounded else f"held-out MSE {e:.4g} against {e_win:.4g}"
        )
        attempt["reason"] = why
        sel["not_kept"][pname] = f"pruning: {why}"
        return choice, attempt
    attempt["reason"] = (
        f"{len(keep) - int(keep.sum())} parameters removed ({form.n_params} to "
        f"{pform.n_params}); held-out MSE {e:.4g} against {e_win:.4g}"
    )
    sel["chosen"] = pname
    sel["reason"] += f"; pruned: {attempt['reason']}"
    diag.update(pdiag)
    return dataclasses.replace(choice, name=pname, form=pform, theta=ptheta), attempt
