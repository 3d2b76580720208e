"""Assessment of a fitted `TaylorModel` on a trajectory: one-step and free-run figures.

`validate` compares the model's one-step predictions (derivatives, or next
states in discrete time, as its formulation defines them) and its free-run
simulation with the measurements, per state; `ValidationReport` holds the
rows and the simulations they came from.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..dynamics.simulation import SimulationResult
from ..exceptions import DataError, SamplingWarning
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
    "residual_analysis",
    "validate",
]


def validate(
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
            validate(model, x[k], nth(u, k), nth(t, k), nth(x_dot, k), **simulate_kwargs)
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
    U = None if u is None else as_2d(u, "u", allow_1d=True)
    with warnings.catch_warnings():  # tt was checked (and warned about) once, above
        warnings.simplefilter("ignore", SamplingWarning)
        measured, predicted = model.one_step(X, U, tt, x_dot)
        sim = model.simulate(X[0], tt, U, **simulate_kwargs)
    one = metrics.nrmse(measured, predicted)
    k = len(sim.t)
    rows = []
    for i, name in enumerate(model.state_names_):
        rows.append(
            {
                "state": name,
                "one_step_nrmse": float(one[i]),
                "free_run_nrmse": float(metrics.nrmse(X[:k, i], sim.x[:, i])[0]),
                "free_run_rmse": float(metrics.rmse(X[:k, i], sim.x[:, i])[0]),
                "free_run_fit_percent": float(metrics.fit_percent(X[:k, i], sim.x[:, i])[0]),
            }
        )
    return ValidationReport(rows=rows, simulation=sim, n_samples=X.shape[0])


@dataclass
class ValidationReport:
    """Per-state validation figures, with the free-run simulation they came from."""

    rows: list[dict[str, Any]]
    simulation: SimulationResult
    n_samples: int
    simulations: list[SimulationResult] | None = None

    def __str__(self) -> str:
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
