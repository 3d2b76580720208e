"""Several input-output models on one record, as MATLAB's ``compare(data, m1, m2)``.

`compare` runs each model's free run (or its ``horizon``-step prediction) from the
same init window and gives one table of RMSE, NRMSE and fit % per model and output;
`Comparison.figure` draws them on one plot. The linear model each fit started from
(``system_.linear``) can join as ``"linear start"`` (`LINEAR`), since every report
compares with it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import DataError
from ..simulation._linear import kalman_smoother
from ..simulation._record import Record
from ..utils._validation import check_is_fitted
from . import metrics

__all__ = ["LINEAR", "Comparison", "compare", "linear_free_run"]

#: The label of the linear model the first model's fit started from.
LINEAR = "linear start"


@dataclass
class Comparison:
    """The table and the outputs of `compare`.

    Attributes
    ----------
    rows : list of dict
        One a model and output: ``model``, ``output``, ``rmse``, ``nrmse``,
        ``fit_percent``, over the samples after ``init_window``.
    outputs : dict
        Each model's label to its outputs ``(K, p)`` on the whole record.
    measured : ndarray (K, p)
    init_window : int
    horizon : int or None
        ``None`` for the free run.
    """

    rows: list[dict[str, Any]]
    outputs: dict[str, np.ndarray]
    measured: np.ndarray
    init_window: int
    horizon: int | None = None
    output_names: list[str] = field(default_factory=list)

    def best(self) -> str:
        """The label with the lowest mean NRMSE over the outputs."""
        means = {
            k: np.mean([r["nrmse"] for r in self.rows if r["model"] == k]) for k in self.outputs
        }
        return min(means, key=lambda k: means[k])

    def __str__(self) -> str:
        what = "free run" if self.horizon is None else f"{self.horizon}-step prediction"
        width = max(12, *(len(r["model"]) for r in self.rows))
        lines = [
            f"{what}, after an init window of {self.init_window} samples",
            f"{'model':<{width}}  {'output':<10} {'RMSE':>11} {'NRMSE':>9} {'fit %':>8}",
        ]
        lines += [
            f"{r['model']:<{width}}  {r['output']:<10} {r['rmse']:>11.4g} {r['nrmse']:>9.4g} "
            f"{r['fit_percent']:>8.2f}"
            for r in self.rows
        ]
        return "\n".join(lines)

    def figure(self) -> Any:
        """The record, a zoomed window and each model's error (`record_figure`)."""
        from ._figures import record_figure

        k = np.arange(len(self.measured), dtype=float)
        label = "sample (grey: end of the init window)" if self.init_window else "sample"
        return record_figure(
            k, self.measured, list(self.outputs.items()), self.output_names, self.init_window, label
        )


def linear_free_run(system: Any, U: np.ndarray, Y: np.ndarray, w: int) -> np.ndarray | None:
    """The free run of the linear model a fit started from, in user units; ``None`` without one.

    Its state at sample 0 is the Kalman smoother's over the init window, as the
    Taylor model's own start is.
    """
    lin = getattr(system, "linear", None)
    if lin is None or system.kind != "latent":
        return None
    Us, Ys = system.scale_u(U), system.scale_y(Y)
    x0 = kalman_smoother(lin, Us[: max(w, 1)], Ys[: max(w, 1)])[0]
    with np.errstate(all="ignore"):
        _, ys = lin.simulate(Us, x0)
    return system.unscale_y(ys)


def compare(
    data: Any,
    *models: Any,
    labels: Sequence[str] | None = None,
    init_window: int | None = None,
    horizon: int | None = None,
    linear: bool = False,
) -> Comparison:
    """Several fitted input-output models on one record: one table, one plot.

    Parameters
    ----------
    data : Record, tuple (u, y), or Input_output_data
        The record (`Record.from_data` reads it).
    *models : TaylorIOModel
        Fitted models with the same inputs and outputs.
    labels : sequence of str, optional
        A label for each model (default ``model 1``, ``model 2``, ...).
    init_window : int, optional
        Samples the initial states come from (default the most any model needs);
        the figures are over the samples after it, the same for every model.
    horizon : int, optional
        Compare ``horizon``-step predictions instead of free runs.
    linear : bool, default False
        Add the linear model the first model's fit started from, labelled `LINEAR`.

    Returns
    -------
    Comparison

    Examples
    --------
    >>> import taylorid as ti
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(600)
    >>> y = np.convolve(u, [0.0, 0.5, 0.25], mode="full")[:600]
    >>> m = ti.TaylorIOModel(n_states=2, degrees=(1,), max_iter=5).fit(u[:400], y[:400])
    >>> c = ti.compare((u[400:], y[400:]), m, labels=["two states"], linear=True)
    >>> [r["model"] for r in c.rows]
    ['two states', 'linear start']
    >>> bool(c.rows[0]["fit_percent"] > 99)
    True
    """
    if not models:
        raise DataError("compare: give at least one fitted model.")
    for mo in models:
        check_is_fitted(mo)
        if mo.system_.kind != "latent":
            raise DataError("compare takes input-output models; this one has measured states.")
    names = labels if labels is not None else [f"model {i + 1}" for i in range(len(models))]
    if len(names) != len(models) or len(set(names)) != len(names):
        raise DataError(
            f"compare: {len(models)} models need as many distinct labels, got {list(names)!r:.120}."
        )
    if linear and LINEAR in names:
        raise DataError(f"compare: the label {LINEAR!r} is the linear start's; choose another.")
    first = models[0]
    for label, mo in zip(names, models, strict=True):
        if list(mo.output_names_) != list(first.output_names_) or mo.n_inputs_ != first.n_inputs_:
            raise DataError(f"compare: {label!r} has other inputs or outputs than {names[0]!r}.")
    rec = Record.from_data(*data) if isinstance(data, tuple) else Record.from_data(data)
    if rec.y is None:
        raise DataError("compare needs measured outputs: give (u, y).")
    U, Y = rec.u, rec.y
    need = max(mo.min_init_window for mo in models)
    w = need if init_window is None else int(init_window)
    if w < need or w >= len(Y):
        raise DataError(f"compare: init_window must be between {need} and {len(Y) - 1}, got {w}.")
    outputs: dict[str, np.ndarray] = {}
    for label, mo in zip(names, models, strict=True):
        if horizon is None:
            outputs[label] = mo.simulate(U, y=Y, init_window=w).y
        else:
            outputs[label] = mo.predict(U, Y, init_window=w, horizon=int(horizon))
    if linear:
        lin = linear_free_run(first.system_, U, Y, w)
        if lin is not None:
            outputs[LINEAR] = lin
    rows = []
    for label, ys in outputs.items():
        with np.errstate(all="ignore"):
            e = [
                metrics.rmse(Y[w:], ys[w:]),
                metrics.nrmse(Y[w:], ys[w:]),
                metrics.fit_percent(Y[w:], ys[w:]),
            ]
        for j, out in enumerate(first.output_names_):
            rows.append(
                {
                    "model": label,
                    "output": out,
                    "rmse": float(e[0][j]),
                    "nrmse": float(e[1][j]),
                    "fit_percent": float(e[2][j]),
                }
            )
    return Comparison(
        rows, outputs, Y, w, None if horizon is None else int(horizon), list(first.output_names_)
    )
