"""Assessment of a fitted `TaylorModel` on a trajectory: one-step and free-run figures.

`validate` compares the model's one-step predictions (derivatives, or next
states in discrete time, as its formulation defines them) and its free-run
simulation with the measurements, per state; `ValidationReport` holds the
rows and the simulations they came from.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..exceptions import DataError, SamplingWarning
from ..simulation._integrate import SimulationResult
from ..utils._validation import as_2d, check_is_fitted, check_time
from . import metrics


class MeasuredStateModel(Protocol):
    """What validation and the report need of a fitted measured-state estimator.

    `TaylorModel` is one; the protocol keeps this layer below the estimators.
    """

    state_names_: list[str]
    n_states_: int
    n_inputs_: int

    def one_step(self, x: Any, u: Any = None, t: Any = None, x_dot: Any = None, **kw: Any) -> Any:
        """Measured and predicted left-hand sides on one trajectory."""
        ...

    def simulate(self, x0: Any, t: Any, u: Any = None, **kw: Any) -> SimulationResult:
        """Free-run simulation."""
        ...


__all__ = [
    "MeasuredStateModel",
    "ResidualAnalysis",
    "ValidationReport",
    "free_run_rows",
    "residual_analysis",
    "validate",
    "validate_outputs",
    "validate_states",
]


def validate(model: Any, *args: Any, **kwargs: Any) -> ValidationReport:
    """Validation figures of a fitted model on data, for either kind of model.

    A measured-state model (``model.system_.kind == "measured"``): one-step and
    free-run figures per state, ``validate(model, x, u, t, x_dot)``
    (`validate_states`). An input-output model: free-run figures per output
    after the init window, ``validate(model, u, y, init_window=...)``
    (`validate_outputs`).

    Examples
    --------
    >>> import taylorid as ti
    >>> t = np.linspace(0, 10, 1001)
    >>> x = np.column_stack([np.sin(t), np.cos(t)])
    >>> rep = ti.validate(ti.TaylorModel(degrees=(1,)).fit(x, t=t), x, t=t)
    >>> bool(rep.rows[0]["free_run_nrmse"] < 1e-3)
    True
    """
    check_is_fitted(model)
    if model.system_.kind == "latent":
        return validate_outputs(model, *args, **kwargs)
    return validate_states(model, *args, **kwargs)


def free_run_rows(
    names: Sequence[str], measured: np.ndarray, simulated: np.ndarray, key: str
) -> list[dict[str, Any]]:
    """RMSE, NRMSE and fit % of each column: the free-run figures of every validation."""
    rows = []
    for i, name in enumerate(names):
        meas, est = measured[:, i], simulated[:, i]
        rows.append(
            {
                key: name,
                "free_run_nrmse": float(metrics.nrmse(meas, est)[0]),
                "free_run_rmse": float(metrics.rmse(meas, est)[0]),
                "free_run_fit_percent": float(metrics.fit_percent(meas, est)[0]),
            }
        )
    return rows


def validate_outputs(
    model: Any,
    u: Any,
    y: Any = None,
    *,
    init_window: int | None = None,
    horizons: Sequence[int] = (1, 10),
) -> ValidationReport:
    """Free-run and k-step figures per output of an input-output model after its init window.

    The initial state comes from the first ``init_window`` samples (default the
    fewest the model needs, `TaylorIOModel.min_init_window`); the figures are over
    the samples after it. ``k_step_nrmse`` holds the NRMSE of the prediction
    ``horizons`` samples ahead (`TaylorIOModel.predict`), which the free run bounds.
    """
    if y is None and hasattr(u, "y"):
        u, y = u.u, u.y
    Y = as_2d(y, "y", allow_1d=True, names=model.output_names_)
    need = model.min_init_window
    w = need if init_window is None else init_window
    if isinstance(w, bool) or not isinstance(w, int | np.integer) or w < need:
        raise DataError(
            f"init_window must be an integer of at least {need} for this model (its "
            f"initial state needs {need} samples), got {init_window!r}."
        )
    w = int(w)
    if w >= len(Y):
        raise DataError(
            f"init_window={w} leaves no samples to validate on: the record has {len(Y)}."
        )
    sim = model.simulate(u, y=Y, init_window=w)
    rows = free_run_rows(model.output_names_, Y[w:], sim.y[w:], "output")
    kept = tuple(int(h) for h in horizons if h < len(Y))
    ahead = model.predict(u, Y, init_window=w, horizon=kept) if kept else {}
    for j, r in enumerate(rows):
        r.update(init_window=w, success=bool(sim.success))
        r["k_step_nrmse"] = {
            h: float(metrics.nrmse(Y[w:, j], yh[w:, j])[0]) for h, yh in ahead.items()
        }
    return ValidationReport(rows=rows, simulation=sim, n_samples=len(Y), predictions=ahead)


def validate_states(
    model: MeasuredStateModel,
    x: Any,
    u: Any = None,
    t: Any = None,
    x_dot: Any = None,
    **simulate_kwargs: Any,
) -> ValidationReport:
    """One-step and free-run NRMSE, RMSE and fit % per state of ``model`` on ``x``.

    NRMSE is normalised by the standard deviation of the measured signal.
    Several experiments (lists) give one row per state and experiment, each
    simulated from its own initial state.
    """
    check_is_fitted(model)
    if isinstance(x, list | tuple):
        n_exp = len(x)

        def nth(v: Any, k: int) -> Any:
            if v is None or (not isinstance(v, list | tuple) and np.ndim(v) == 0):
                return v
            if not isinstance(v, list | tuple) or len(v) != n_exp:
                raise DataError(
                    f"x is a list of {n_exp} experiments; pass lists for u, t, x_dot too."
                )
            return v[k]

        reports = [
            validate_states(model, x[k], nth(u, k), nth(t, k), nth(x_dot, k), **simulate_kwargs)
            for k in range(n_exp)
        ]
        rows = [dict(r, experiment=k) for k, rep in enumerate(reports) for r in rep.rows]
        return ValidationReport(
            rows=rows,
            simulation=reports[0].simulation,
            n_samples=sum(r.n_samples for r in reports),
            simulations=[r.simulation for r in reports],
        )
    X = as_2d(x, "x", names=model.state_names_)
    if t is None:
        raise DataError("validate needs t (sample times or the sampling interval).")
    tt = (
        check_time(t, X.shape[0])
        if model.time == "continuous"
        else np.arange(X.shape[0], dtype=float)
    )
    U = None if u is None else as_2d(u, "u", allow_1d=True, names=model.input_names_)
    with warnings.catch_warnings():  # tt was checked (and warned about) once, above
        warnings.simplefilter("ignore", SamplingWarning)
        measured, predicted = model.one_step(X, U, tt, x_dot)
        sim = model.simulate(U, t=tt, x0=X[0], **simulate_kwargs)
    one = metrics.nrmse(measured, predicted)
    k = len(sim.t)
    rows = free_run_rows(model.state_names_, X[:k], sim.x, "state")
    for row, nrmse in zip(rows, one, strict=True):
        row["one_step_nrmse"] = float(nrmse)
    return ValidationReport(rows=rows, simulation=sim, n_samples=X.shape[0])


@dataclass
class ValidationReport:
    """Per-state validation figures, with the free-run simulation they came from.

    ``predictions`` holds an input-output model's k-step predictions ``{k: (K, p)}``,
    user units, behind its ``k_step_nrmse`` figures.
    """

    rows: list[dict[str, Any]]
    simulation: SimulationResult
    n_samples: int
    simulations: list[SimulationResult] | None = None
    predictions: dict[int, np.ndarray] | None = None

    def __str__(self) -> str:
        if self.rows and "output" in self.rows[0]:
            ks = list(self.rows[0].get("k_step_nrmse", {}))
            head = "".join(f"{f'{h}-step NRMSE':>14}" for h in ks)
            lines = ["  output   free-run RMSE   NRMSE    fit %" + head]
            lines += [
                f"{r['output']:>8} {r['free_run_rmse']:>15.6g} {r['free_run_nrmse']:>7.4f} "
                f"{r['free_run_fit_percent']:>8.2f}"
                + "".join(f"{r['k_step_nrmse'][h]:>14.4g}" for h in ks)
                for r in self.rows
            ]
            lines.append(f"(after an init window of {self.rows[0]['init_window']} samples)")
            if not self.simulation.success:
                lines.append(f"free run: {self.simulation.message}")
            return "\n".join(lines)
        multi = any("experiment" in r for r in self.rows)
        head = f"{'state':>8} {'one-step NRMSE':>15} {'free-run NRMSE':>15} {'fit %':>8}"
        lines = [("experiment " if multi else "") + head]
        for r in self.rows:
            lines.append(
                (f"{r['experiment']:>10} " if multi else "")
                + f"{r['state']:>8} {r['one_step_nrmse']:>15.4g} {r['free_run_nrmse']:>15.4g} "
                f"{r['free_run_fit_percent']:>8.2f}"
            )
        for sim in self.simulations or [self.simulation]:
            if not sim.success:
                lines.append(f"free run stopped early: {sim.message}")
        return "\n".join(lines)


@dataclass
class ResidualAnalysis:
    """Residual whiteness and input-residual independence, as MATLAB's ``resid`` shows them.

    Attributes
    ----------
    lags : ndarray (K + 1,)
        Lags 0..K of the autocorrelations.
    acf : ndarray (n, K + 1)
        Normalised autocorrelation of each residual (1 at lag 0).
    cross_lags : ndarray (2K + 1,)
        Lags -K..K of the cross-correlations.
    ccf : ndarray (m, n, 2K + 1)
        Normalised cross-correlation of each input with each residual; at
        lag ``k`` it pairs ``u[t]`` with ``e[t + k]``.
    band : float
        The 95 % band ``1.96 / sqrt(N)`` of a white residual independent of the input.
    """

    lags: np.ndarray
    acf: np.ndarray
    cross_lags: np.ndarray
    ccf: np.ndarray
    band: float

    def outside(self) -> tuple[np.ndarray, np.ndarray]:
        """Fraction of lags (1..K; all cross lags) outside the band, per residual."""
        a = np.mean(np.abs(self.acf[:, 1:]) > self.band, axis=1)
        c = np.mean(np.abs(self.ccf) > self.band, axis=2) if self.ccf.size else self.ccf[..., 0]
        return a, c


def residual_analysis(
    e: np.ndarray, u: np.ndarray | None = None, max_lag: int = 25
) -> ResidualAnalysis:
    """Autocorrelation of the residuals ``e`` (N, n) and their cross-correlation with ``u``.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> ra = residual_analysis(rng.standard_normal((5000, 1)), rng.standard_normal((5000, 1)))
    >>> bool(np.mean(np.abs(ra.acf[0, 1:]) < ra.band) > 0.8), ra.ccf.shape
    (True, (1, 1, 51))
    """
    e = np.asarray(e, dtype=np.float64)
    e = e.reshape(len(e), -1)
    ok = np.all(np.isfinite(e), axis=1)  # a diverged stretch drops out, inputs with it
    e = e[ok]
    N = e.shape[0]
    K = int(min(max_lag, max(N - 1, 0)))
    ec = e - e.mean(axis=0)
    se = np.sqrt(np.sum(ec**2, axis=0))
    se[se == 0] = 1.0
    acf = np.array([[ec[k:, i] @ ec[: N - k, i] for k in range(K + 1)] for i in range(e.shape[1])])
    acf /= (se**2)[:, None]
    cross_lags = np.arange(-K, K + 1)
    if u is None or np.size(u) == 0:
        ccf = np.zeros((0, e.shape[1], 2 * K + 1))
    else:
        U = np.asarray(u, dtype=np.float64).reshape(len(u), -1)[: len(ok)][ok]
        uc = U - U.mean(axis=0)
        su = np.sqrt(np.sum(uc**2, axis=0))
        su[su == 0] = 1.0
        ccf = np.empty((U.shape[1], e.shape[1], 2 * K + 1))
        for j in range(U.shape[1]):
            for i in range(e.shape[1]):
                for c, k in enumerate(cross_lags):
                    a, b = (uc[: N - k, j], ec[k:, i]) if k >= 0 else (uc[-k:, j], ec[: N + k, i])
                    ccf[j, i, c] = a @ b / (su[j] * se[i])
    return ResidualAnalysis(np.arange(K + 1), acf, cross_lags, ccf, 1.96 / np.sqrt(max(N, 1)))
