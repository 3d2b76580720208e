"""Model selection: degrees, sparsity and regularisation by cross-validation or AIC/BIC.

Cross-validation folds are whole experiments (leave one trajectory out); a
single long record is cut into ``n_folds`` contiguous blocks that are treated
as separate experiments, so no fold's derivative estimate or integral window
crosses into another's. The score is the one-step NRMSE of the derivatives
(or of the next state, in discrete time) on the held-out fold, averaged over
states; lower is better.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import DataError, IllConditionedWarning
from ..reporting import metrics
from ..utils._params import ParamsMixin
from ..utils._validation import as_list
from ._model import TaylorModel

__all__ = ["SelectionResult", "information_criterion", "select_model"]


def _clone(model: TaylorModel, **params: Any) -> TaylorModel:
    p = model.get_params(deep=False)
    solver = p.get("solver")
    if isinstance(solver, ParamsMixin):
        p["solver"] = type(solver)(**solver.get_params(deep=False))
    m = type(model)(**p)
    return m.set_params(**params) if params else m


def information_criterion(model: TaylorModel, kind: str = "bic") -> float:
    """AIC or BIC of a fitted least-squares model, summed over the state equations.

    Per equation ``N ln(RSS/N) + c k`` with ``k`` the number of nonzero
    coefficients and ``c = 2`` (AIC) or ``ln N`` (BIC).
    """
    d = model.diagnostics_
    if "residual_norm" not in d:
        raise DataError(
            "Information criteria need a solver that reports residuals (lstsq, ridge, stlsq)."
        )
    N = d["n_samples"]
    rss = np.asarray(d["residual_norm"])[: model.n_states_] ** 2
    k = np.count_nonzero(model.coef_, axis=1)
    c = 2.0 if kind == "aic" else np.log(N) if kind == "bic" else None
    if c is None:
        raise ValueError(f"kind must be 'aic' or 'bic', got {kind!r}.")
    return float(np.sum(N * np.log(np.maximum(rss, 1e-300) / N) + c * k))


@dataclass
class SelectionResult:
    """The best candidate refitted on all data, and the score of every candidate."""

    best_params: dict[str, Any]
    best_model: TaylorModel
    table: list[dict[str, Any]]
    criterion: str

    def __str__(self) -> str:
        lines = [f"{'candidate':<48} {self.criterion:>12}"]
        for row in self.table:
            mark = " *" if row["params"] == self.best_params else ""
            lines.append(f"{_label(row['params']):<48} {row['score']:>12.5g}{mark}")
        return "\n".join(lines)


def _label(params: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in params.items()) or "(base)"


def _folds(xs: list, others: dict[str, list | None], n_folds: int) -> tuple[list, dict]:
    if len(xs) > 1:
        return xs, others
    x = xs[0]
    n = np.asarray(x).shape[0]
    edges = np.linspace(0, n, n_folds + 1).astype(int)
    new_x = [np.asarray(x)[a:b] for a, b in itertools.pairwise(edges)]
    new = {}
    for k, v in others.items():
        if v is None:
            new[k] = None
        elif k == "t" and np.ndim(v[0]) == 0:
            new[k] = [v[0]] * n_folds
        else:
            arr = np.asarray(v[0])
            new[k] = [arr[a:b] for a, b in itertools.pairwise(edges)]
    return new_x, new


def select_model(
    base: TaylorModel,
    candidates: Iterable[dict[str, Any]],
    x: Any,
    u: Any = None,
    t: Any = None,
    x_dot: Any = None,
    *,
    criterion: str = "cv",
    n_folds: int = 5,
) -> SelectionResult:
    """Choose among parameter sets for ``base`` by cross-validation or AIC/BIC.

    Parameters
    ----------
    base : TaylorModel
        The model whose parameters the candidates override.
    candidates : iterable of dict
        Parameter sets, e.g. ``[{"degrees": (1,)}, {"degrees": (1, 3)},
        {"solver": STLSQ(0.01)}]``; nested names like ``solver__alpha`` work.
    x, u, t, x_dot
        Data as for `TaylorModel.fit` (lists for several experiments).
    criterion : {"cv", "aic", "bic"}
    n_folds : int
        Blocks for a single record (several experiments: one fold each).

    Examples
    --------
    >>> from taylorid.studies.systems import Duffing
    >>> t = np.linspace(0, 40, 4001)
    >>> d = Duffing().simulate(t, np.sin(0.9 * t))
    >>> res = select_model(TaylorModel(), [{"degrees": (1,)}, {"degrees": (1, 3)}], d.x, d.u, t)
    >>> res.best_params
    {'degrees': (1, 3)}
    """
    cands = [dict(c) for c in candidates]
    if not cands:
        raise ValueError("candidates must hold at least one parameter set.")
    xs = as_list(x)
    others = {"u": as_list(u), "t": as_list(t), "x_dot": as_list(x_dot)}
    if others["t"] is not None and len(others["t"]) == 1 and len(xs) > 1:
        others["t"] = others["t"] * len(xs)
    rows = []
    for params in cands:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IllConditionedWarning)
            if criterion in ("aic", "bic"):
                m = _clone(base, **params).fit(
                    _unlist(xs),
                    _unlist(others["u"]),
                    t=_unlist(others["t"]),
                    x_dot=_unlist(others["x_dot"]),
                )
                score = information_criterion(m, criterion)
            elif criterion == "cv":
                score = _cv_score(base, params, xs, others, n_folds)
            else:
                raise ValueError(f"criterion must be 'cv', 'aic' or 'bic', got {criterion!r}.")
        rows.append({"params": params, "score": score})
    best = min(rows, key=lambda r: r["score"])["params"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IllConditionedWarning)
        model = _clone(base, **best).fit(
            _unlist(xs),
            _unlist(others["u"]),
            t=_unlist(others["t"]),
            x_dot=_unlist(others["x_dot"]),
        )
    return SelectionResult(best_params=best, best_model=model, table=rows, criterion=criterion)


def _unlist(v: list | None) -> Any:
    if v is None:
        return None
    return v[0] if len(v) == 1 else v


def _cv_score(
    base: TaylorModel,
    params: dict[str, Any],
    xs: list,
    others: dict[str, list | None],
    n_folds: int,
) -> float:
    fx, fo = _folds(xs, others, n_folds)
    k = len(fx)
    if k < 2:
        raise DataError("Cross-validation needs at least two experiments or n_folds >= 2.")
    scores = []
    for i in range(k):
        train = [j for j in range(k) if j != i]

        def pick(v: list | None, idx: Sequence[int]) -> Any:
            return None if v is None else [v[j] for j in idx]

        m = _clone(base, **params)
        try:
            m.fit(
                [fx[j] for j in train],
                pick(fo["u"], train),
                t=pick(fo["t"], train),
                x_dot=pick(fo["x_dot"], train),
            )
        except DataError:
            return float("inf")
        X = np.asarray(fx[i], dtype=float)
        U = None if fo["u"] is None else np.asarray(fo["u"][i], dtype=float)
        t_i = None if fo["t"] is None else fo["t"][i]
        xd_i = None if fo["x_dot"] is None else np.asarray(fo["x_dot"][i], dtype=float)
        measured, predicted = m.one_step(X, U, t_i, xd_i)  # as the model's formulation defines
        scores.append(float(np.mean(metrics.nrmse(measured, predicted))))
    return float(np.mean(scores))
