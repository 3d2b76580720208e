"""`TaylorIOModel`: Taylor state-space models identified from inputs and outputs alone.

The paper's form with latent states: ``x[k+1] = f(x[k], u[k])`` (or
``x' = f(x, u)``), ``y = g(x, u)``, each a linear part plus Taylor terms of the
chosen degrees over ``[x, u]``. Nothing but ``u`` and ``y`` is measured, so:

1. a linear model by subspace identification (`taylorid.subspace.n4sid`),
   stabilised if need be, gives the linear part and, through the Kalman
   smoother, a state sequence;
2. the Taylor terms are fitted by least squares on those states (the paper's
   linear-algebra step, on estimated states), kept only if they simulate
   better on held-out data than the linear model;
3. the simulation error is minimised with exact gradients
   (`taylorid.simerror`): first on short windows started from the smoothed
   states, then on long windows, stopping early on a held-out part of the
   estimation data.

``structure="lagged"`` fits the lagged-output (NARX) form instead, with FROLS
term selection and the same simulation-error refinement.
"""

from __future__ import annotations

import time as _time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import metrics
from ._params import ParamsMixin
from ._validation import as_2d, check_is_fitted
from .exceptions import DataError, ModelFileError
from .forms import LaggedForm, StateSpaceForm
from .iofile import io_parts, io_section
from .ioinit import init_lagged, init_state
from .modelfile import read_document, write_document
from .records import IOSimulation, as_records, is_io_data
from .simerror import (
    Windows,
    levenberg_marquardt,
    make_windows,
    refresh_initial_states,
    simulate_windows,
    window_mse,
    window_residuals,
)
from .subspace import LinearStateSpace, kalman_smoother

__all__ = ["TaylorIOModel"]


#: Levenberg-Marquardt iterations between two re-estimations of the windows' initial states.
ROUND = 15


def _stage_summary(length: int, burn: int, windows: int, rounds: list[dict[str, Any]]) -> dict:
    times = [r["seconds_per_iteration"] for r in rounds if r["seconds_per_iteration"]]
    return {
        "window": length,
        "burn": burn,
        "windows": windows,
        "rounds": len(rounds),
        "iterations": sum(r["iterations"] for r in rounds),
        "cost_first": rounds[0]["cost_first"],
        "cost_last": rounds[-1]["cost_last"],
        "held_out_best": min(r["held_out_best"] for r in rounds),
        "seconds_per_iteration": float(np.median(times)) if times else None,
        "stopped": rounds[-1]["stopped"],
    }


class TaylorIOModel(ParamsMixin):
    """Nonlinear state-space model with latent states, identified from inputs and outputs.

    ``x[k+1] = f(x[k], u[k])`` (``time="discrete"``) or ``x' = f(x, u)``
    (``"continuous"``) and ``y = g(x, u)``, each ``f_i``, ``g_j`` a linear part
    plus the Taylor terms of ``degrees`` over ``[x, u]`` (the paper's basis).
    Inputs and outputs are scaled to zero mean and unit deviation inside;
    ``equations()`` says how.

    Parameters
    ----------
    n_states : int or "auto", default "auto"
        State dimension; ``"auto"`` picks the smallest order whose linear
        model simulates within 5 % of the best on the held-out data.
    degrees : sequence of int, default (2, 3)
        Degrees of the nonlinear Taylor terms (the linear part is always there);
        ``()`` gives the linear model.
    structure : {"state", "lagged"}
        ``"lagged"``: ``y[k] = f(y[k-1..k-na], u[k-d..k-nb])`` (polynomial NARX),
        with ``lags=(na, nb)`` and FROLS term selection.
    lags : (int, int), default (4, 4)
        Output and input lags of the lagged form.
    feedthrough : bool, default True
        ``u[k]`` enters ``g`` (the state form's ``D`` and its Taylor terms) or
        the lagged form's regressors.
    nonlinear_output : bool, default False
        Taylor terms in ``g`` as well as in ``f`` (state form). Off by default:
        ``y`` can itself be taken as a state coordinate, so output terms add
        nothing the states cannot carry, and they extrapolate worse.
    term_selection : {"frols", None}, default "frols"
        Lagged form only: choose the terms by FROLS and AIC.
    include_bias : bool, default True
        Constant terms in ``f`` and ``g``. Inputs and outputs are centred, so a
        polynomial about the physical zero (an odd cubic, say) has a constant
        and lower-degree terms about the data's means: the constant is needed.
    time : {"discrete", "continuous"}
        Continuous time integrates ``f`` by RK4 on the sample grid, input held.
    substeps : int, default 1
        RK4 steps per sample interval (continuous time).
    horizon : int, optional
        Block rows of the subspace step (default ``max(10, 2 n)``).
    window : int, optional
        Length of the short simulation windows (default from the linear
        model's settling time); the long windows are 8 times as long.
    max_iter : int, default 100
        Levenberg-Marquardt iterations at most, per stage.
    patience : int, default 10
        Iterations without a better held-out error before stopping.
    validation_fraction : float, default 0.2
        The tail of each estimation record held out for early stopping and
        for the order and initialisation choices.
    max_order : int, default 6
        The largest order ``n_states="auto"`` tries.
    stress_factor : float or None, default 1.25
        Robustness check on estimation data: the model returned must not escape
        (states non-finite) over the long windows it was fitted on, with the
        estimation input scaled by this factor; otherwise an earlier iterate
        that does not is returned (see ``diagnostics_["stress_test"]``). A prior
        that holds for dissipative physical systems; for a system that truly
        escapes at larger inputs, set ``None`` to skip the check.

    Attributes
    ----------
    coef_ : ndarray
        State-equation coefficients ``F`` (n, Lf) over ``feature_names_``.
    coef_output_ : ndarray
        Output-equation coefficients ``G`` (p, Lg) over ``output_feature_names_``.
    linear_ : LinearStateSpace
        The subspace model the fit started from (scaled coordinates).
    diagnostics_ : dict
        Order choice, initialisation choice, each stage's costs and timings.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> u = 0.3 * rng.normal(size=(3000, 1))
    >>> x = np.zeros(2); y = np.empty(3000)
    >>> for k in range(3000):
    ...     y[k] = x[0]
    ...     x = np.array([0.8 * x[0] + 0.3 * x[1], -0.3 * x[0] + 0.8 * x[1] + u[k, 0]
    ...                   - 0.1 * x[0] ** 3])
    >>> model = TaylorIOModel(n_states=2, degrees=(3,), max_iter=30).fit(u, y)
    >>> sim = model.predict(u[2000:], y[2000:], init_window=10)
    >>> bool(metrics.nrmse(y[2010:, None], sim[10:])[0] < 0.01)
    True
    """

    def __init__(
        self,
        n_states: int | str = "auto",
        degrees: Sequence[int] = (2, 3),
        *,
        structure: str = "state",
        lags: tuple[int, int] = (4, 4),
        feedthrough: bool = True,
        nonlinear_output: bool = False,
        term_selection: str | None = "frols",
        include_bias: bool = True,
        time: str = "discrete",
        substeps: int = 1,
        horizon: int | None = None,
        window: int | None = None,
        max_iter: int = 100,
        patience: int = 10,
        validation_fraction: float = 0.2,
        max_order: int = 6,
        stress_factor: float | None = 1.25,
    ) -> None:
        self.n_states = n_states
        self.degrees = degrees
        self.structure = structure
        self.lags = lags
        self.feedthrough = feedthrough
        self.nonlinear_output = nonlinear_output
        self.term_selection = term_selection
        self.include_bias = include_bias
        self.time = time
        self.substeps = substeps
        self.horizon = horizon
        self.window = window
        self.max_iter = max_iter
        self.patience = patience
        self.validation_fraction = validation_fraction
        self.max_order = max_order
        self.stress_factor = stress_factor

    # ------------------------------------------------------------------ checks
    def _check_params(self) -> tuple[int, ...]:
        if self.structure not in ("state", "lagged"):
            raise DataError(f"structure must be 'state' or 'lagged', got {self.structure!r}.")
        if self.time not in ("discrete", "continuous"):
            raise DataError(f"time must be 'discrete' or 'continuous', got {self.time!r}.")
        if self.structure == "lagged" and self.time != "discrete":
            raise DataError("The lagged form is a discrete-time form; use time='discrete'.")
        degs = self.degrees
        if isinstance(degs, str | bytes) or not isinstance(degs, Sequence):
            raise DataError(f"degrees must be a sequence of integers, got {degs!r}.")
        out = []
        for d in degs:
            if isinstance(d, bool) or not isinstance(d, int | np.integer) or d < 2 or d > 9:
                raise DataError(
                    f"degrees of the Taylor terms must be integers from 2 to 9 (the linear "
                    f"part is always included), got {d!r} in {tuple(degs)!r}."
                )
            out.append(int(d))
        n = self.n_states
        if not (
            n == "auto" or (isinstance(n, int | np.integer) and not isinstance(n, bool) and n >= 1)
        ):
            raise DataError(f"n_states must be a positive integer or 'auto', got {n!r}.")
        if self.structure == "lagged":
            lags = self.lags
            if (
                not isinstance(lags, Sequence)
                or len(lags) != 2
                or not all(isinstance(v, int | np.integer) and v >= 0 for v in lags)
                or lags[0] < 1
            ):
                raise DataError(f"lags must be (na >= 1, nb >= 0) integers, got {lags!r}.")
        if not 0.05 <= float(self.validation_fraction) <= 0.5:
            raise DataError(
                f"validation_fraction must be between 0.05 and 0.5, got {self.validation_fraction}."
            )
        for name in ("max_iter", "patience", "substeps", "max_order"):
            v = getattr(self, name)
            if (
                not isinstance(v, int | np.integer)
                or isinstance(v, bool)
                or v < (0 if name == "max_iter" else 1)
            ):
                raise DataError(f"{name} must be a positive integer, got {v!r}.")
        return tuple(out)

    # ------------------------------------------------------------------ fitting
    def fit(
        self,
        u: Any,
        y: Any = None,
        *,
        dt: float | None = None,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
    ) -> TaylorIOModel:
        """Identify the model from input-output records.

        Parameters
        ----------
        u : array (K, m), list of arrays, or Input_output_data (or a list of them)
            Inputs; with ``Input_output_data`` objects, ``y`` and ``dt`` come from them.
        y : array (K, p) or list of arrays
            Outputs, one record per input record.
        dt : float, optional
            Sample time (required for ``time="continuous"``; default 1).
        input_names, output_names : sequence of str, optional
            Names used by ``equations()`` and the model file.
        """
        t_start = _time.perf_counter()
        degs = self._check_params()
        self.degrees_ = degs
        records, dt, _ = as_records(u, y, dt)
        if self.time == "continuous" and dt is None:
            raise DataError("time='continuous' needs the sample time: fit(u, y, dt=...).")
        self.dt_ = float(dt) if dt is not None else 1.0
        self._set_names(records, input_names, output_names)
        self._set_scaling(records)
        scaled = [(self._scale_u(U), self._scale_y(Y)) for U, Y in records]
        est, held = self._split(scaled)
        diag: dict[str, Any] = {}
        if self.structure == "lagged":
            form, theta0, prep = init_lagged(self, est, held, degs, diag)
        else:
            form, theta0, prep = init_state(self, scaled, est, held, degs, diag)
        theta = self._minimise(form, theta0, prep, diag)
        self._set_fitted(form, theta, diag, _time.perf_counter() - t_start)
        return self

    def _set_names(self, records: list, input_names: Any, output_names: Any) -> None:
        m, p = records[0][0].shape[1], records[0][1].shape[1]
        self.n_inputs_, self.n_outputs_ = m, p
        self.input_names_ = _names(input_names, m, "u", "input_names")
        self.output_names_ = _names(output_names, p, "y", "output_names")

    def _set_scaling(self, records: list) -> None:
        U = np.vstack([r[0] for r in records])
        Y = np.vstack([r[1] for r in records])
        self.u_mean_, self.y_mean_ = U.mean(axis=0), Y.mean(axis=0)
        su, sy = U.std(axis=0), Y.std(axis=0)
        flat = np.flatnonzero(sy <= 1e-12 * np.maximum(np.abs(self.y_mean_), 1.0))
        if flat.size:
            raise DataError(
                f"Output {self.output_names_[flat[0]]!r} is constant in the estimation data "
                f"(value {self.y_mean_[flat[0]]:.6g}): there is nothing to identify."
            )
        self.u_std_ = np.where(su > 0, su, 1.0)
        self.y_std_ = sy

    def _scale_u(self, U: np.ndarray) -> np.ndarray:
        return (U - self.u_mean_) / self.u_std_

    def _scale_y(self, Y: np.ndarray) -> np.ndarray:
        return (Y - self.y_mean_) / self.y_std_

    def _split(self, scaled: list) -> tuple[list, list]:
        """The first part of each record for fitting; the tail held out."""
        est, held = [], []
        f = float(self.validation_fraction)
        for r, (U, Y) in enumerate(scaled):
            K = len(Y)
            cut = round(K * (1 - f))
            if K < 40:
                raise DataError(
                    f"Record {r} has {K} samples: too short to fit and hold out data "
                    f"(need at least 40)."
                )
            est.append((U[:cut], Y[:cut], slice(0, cut), r))
            held.append((U[cut:], Y[cut:], slice(cut, K), r))
        return est, held

    # ------------------------------------------------------------ minimisation
    def _minimise(self, form, theta, prep, diag) -> np.ndarray:
        """Levenberg-Marquardt by stages (short, then long windows), in rounds.

        Each round first re-estimates every window's initial state from its own
        burn-in samples with the current model (held-out windows too), then runs
        up to ``ROUND`` iterations; a stage ends when a round no longer improves
        the held-out error, or its iterations are spent.
        """
        bound = prep["bound"]
        stages = []
        candidates = [theta]  # the start, then each round's best: the fallbacks, in order
        for length, burn in prep["stages"] if self.max_iter > 0 else []:
            win = make_windows(prep["records"], length, burn)
            held = prep["held"]
            budget, best_val, rounds = int(self.max_iter), np.inf, []
            while budget > 0:
                win = refresh_initial_states(form, theta, win, bound)
                held = refresh_initial_states(form, theta, held, bound)

                def fun(th: np.ndarray, jac: bool, win: Windows = win):
                    return window_residuals(form, th, win, bound, jac)

                def held_cost(th: np.ndarray, held: Windows = held) -> float:
                    return window_mse(form, th, held, bound)

                theta, trace = levenberg_marquardt(
                    fun,
                    theta,
                    held_out=held_cost,
                    max_iter=min(ROUND, budget),
                    patience=int(self.patience),
                )
                rounds.append(trace.as_dict())
                candidates.append(theta)
                budget -= max(len(trace.cost) - 1, 1)
                val = min(trace.held_out)
                if val >= best_val * (1 - 1e-3):
                    break
                best_val = val
            stages.append(_stage_summary(length, burn, len(win.x0), rounds))
            prep["held"] = held
        diag["stages"] = stages
        theta = self._robust(form, candidates, prep, diag)
        diag["held_out_mse"] = window_mse(form, theta, prep["held"], bound)
        return theta

    def _robust(self, form, candidates: list[np.ndarray], prep, diag) -> np.ndarray:
        """The latest candidate that does not run away when the estimation input is scaled up.

        A polynomial model can be accurate on its data and still run away just
        outside it: a finite escape, to infinity within a few hundred samples.
        The estimation records, with their input times ``stress_factor``, are
        simulated over the horizon the model was fitted on (the long windows,
        each from its smoothed state); a candidate fails if its states become
        non-finite or pass a million times the data's state range. Over that
        horizon slow drift (a plant with an integrator, under a changed input)
        stays bounded and passes. The one before a failing candidate (an earlier
        round's best, finally the start) is tried next.
        """
        if self.stress_factor is None:
            return candidates[-1]
        c = float(self.stress_factor)
        length = prep["stages"][-1][0]
        stressed = [(c * U, Y, X) for U, Y, X in prep["records"]]
        win = make_windows(stressed, length, 0)
        limit = 1e6 * max(float(np.abs(X).max()) for _, _, X in prep["records"])
        for i, th in enumerate(reversed(candidates)):
            _, _, X = simulate_windows(form, th, win.x0, win.u, states=True)
            if np.all(np.isfinite(X)) and np.abs(X).max() <= limit:
                diag["stress_test"] = {"factor": c, "horizon": int(length), "rejected": i}
                return th
        diag["stress_test"] = {"factor": c, "rejected": len(candidates)}
        warnings.warn(
            f"No candidate model stays bounded with the estimation input scaled by {c}; "
            "returning the last one. Its free run may diverge.",
            UserWarning,
            stacklevel=4,
        )
        return candidates[-1]

    @classmethod
    def from_parts(
        cls,
        params: dict[str, Any],
        form: StateSpaceForm | LaggedForm,
        theta: np.ndarray,
        *,
        dt: float,
        names: tuple[list[str], list[str]],
        scales: dict[str, np.ndarray],
        linear: LinearStateSpace | None = None,
    ) -> TaylorIOModel:
        """A fitted model rebuilt from its parts: what the model-file reader uses.

        ``scales`` holds ``u_mean``, ``u_std``, ``y_mean``, ``y_std``; ``names``
        the input and output names.
        """
        model = cls(**params)
        degs = model._check_params()
        model.dt_ = float(dt)
        model.input_names_, model.output_names_ = list(names[0]), list(names[1])
        model.n_inputs_, model.n_outputs_ = len(names[0]), len(names[1])
        model.u_mean_, model.u_std_ = scales["u_mean"], scales["u_std"]
        model.y_mean_, model.y_std_ = scales["y_mean"], scales["y_std"]
        if linear is not None:
            model.linear_ = linear
        model.degrees_ = degs
        model._set_fitted(form, theta, {}, 0.0)
        return model

    def to_dict(self) -> dict[str, Any]:
        """The fitted model as plain JSON values: a model file's ``model`` section."""
        check_is_fitted(self)
        return io_section(self)

    @classmethod
    def from_dict(cls, section: Any, where: str = "model") -> TaylorIOModel:
        """A fitted model from a ``model`` section, checked field by field (`to_dict`'s inverse)."""
        parts = io_parts(section, where)
        expected = parts.pop("feature_names")
        model = cls.from_parts(**parts)
        if list(model.feature_names_) != expected:
            raise ModelFileError(
                f"{where}: field 'model.feature_names' do not match the basis the other "
                f"fields describe."
            )
        model.provenance_ = {}
        return model

    def save(
        self, path: Any, *, provenance: dict[str, Any] | None = None, inputs: Sequence[Any] = ()
    ) -> None:
        """Write the fitted model to a versioned JSON file (kind ``"io"``), atomically."""
        write_document(path, "io", self.to_dict(), self.diagnostics_, provenance, inputs=inputs)

    @classmethod
    def load(cls, path: Any) -> TaylorIOModel:
        """Read a model file of kind ``"io"``; it is validated, and nothing in it is executed."""
        kind, section, doc = read_document(path)
        if kind != "io":
            where = Path(path).name
            raise ModelFileError(f"{where} holds a measured-state model; use TaylorModel.load.")
        model = cls.from_dict(section, Path(path).name)
        model.diagnostics_, model.provenance_ = doc["diagnostics"], doc["provenance"]
        return model

    def _set_fitted(self, form, theta, diag, seconds) -> None:
        self.form_ = form
        self.theta_ = theta
        if isinstance(form, StateSpaceForm):
            self.coef_, self.coef_output_ = form.unpack(theta)
            self.n_states_ = form.n
            names = [f"x{i + 1}" for i in range(form.n)]
            self.state_names_ = names
            self.feature_names_ = form.lib_f.get_feature_names(names + self._u_sym())
            zg = names + (self._u_sym() if self.feedthrough else [])
            self.output_feature_names_ = form.lib_g.get_feature_names(zg)
        else:
            Theta = form.unpack(theta)
            self.coef_ = self.coef_output_ = Theta
            self.n_states_ = form.n
            self.state_names_ = form.state_names(self._y_sym(), self._u_sym())
            self.feature_names_ = form.lib.get_feature_names(
                form.regressor_names(self._y_sym(), self._u_sym())
            )
            self.output_feature_names_ = self.feature_names_
        diag["fit_seconds"] = seconds
        diag["n_parameters"] = int(form.n_params)
        self.diagnostics_ = diag

    def _u_sym(self) -> list[str]:
        return [f"{nm}~" for nm in self.input_names_]

    def _y_sym(self) -> list[str]:
        return [f"{nm}~" for nm in self.output_names_]

    # ------------------------------------------------------------- prediction
    def initial_state(self, u: Any, y: Any, init_window: int) -> np.ndarray:
        """The state at sample 0 that best explains the first ``init_window`` samples.

        State form: the linear model's Kalman smoother over the window gives a
        start, then Gauss-Newton on the model's own simulated outputs over the
        window (exact sensitivities with respect to ``x0``). Lagged form: the
        window holds the lags themselves, so the state (at sample ``init_window``,
        the first one simulated) is read from it. The state is in the model's
        scaled coordinates.
        """
        check_is_fitted(self, "theta_")
        U = self._scale_u(as_2d(u, "u", allow_1d=True))
        Y = self._scale_y(as_2d(y, "y", allow_1d=True))
        w = int(init_window)
        need = self.min_init_window
        if w < need or w > len(Y):
            raise DataError(
                f"init_window={w} is too short for this model's {self.n_states_} states: it "
                f"needs at least {need} samples (and at most the record's {len(Y)})."
                if w < need
                else f"init_window={w} is longer than the record ({len(Y)} samples)."
            )
        if isinstance(self.form_, LaggedForm):
            # the window at sample w holds y[w-1..w-na], u[w-1..]: all inside the init window
            pad = lambda a: np.vstack([a[:w], np.zeros((1, a.shape[1]))])  # noqa: E731 (unread row)
            return self.form_.lag_states(pad(U), pad(Y))[w]
        lin = self.linear_
        x0 = kalman_smoother(lin, U[:w], Y[:w])[0]
        bound = 10.0 * max(float(np.abs(x0).max()), 10.0)

        def fun(x: np.ndarray, jac: bool):
            ys, dx, _ = simulate_windows(
                self.form_, self.theta_, x[None], U[None, :w], wrt_x0=jac, bound=bound
            )
            r = (ys[0] - Y[:w]).reshape(-1)
            return r, (dx[0].reshape(len(r), -1) if jac else None)

        x0, _ = levenberg_marquardt(fun, x0, max_iter=30, patience=30)
        return x0

    def rest_state(self, u: Any = None) -> np.ndarray:
        """The equilibrium for a constant input (default zero): where a record at rest starts.

        Newton's method on the one-step map, ``x = f(x, u)`` (discrete) or ``f(x, u) = 0``
        (continuous), with the form's exact Jacobian, from the scaled origin. For the
        lagged form this is the window of constant outputs at the equilibrium.
        """
        check_is_fitted(self, "theta_")
        u0 = np.zeros(self.n_inputs_) if u is None else np.asarray(u, dtype=float).reshape(-1)
        if u0.shape != (self.n_inputs_,):
            raise DataError(f"rest_state: expected {self.n_inputs_} input values, got {u0.size}.")
        us = self._scale_u(u0[None])
        form, n = self.form_, self.n_states_
        sa, oa = form.split(self.theta_)
        x = np.zeros((1, n))
        P = form.n_params
        S0 = np.zeros((1, n, P + n))
        S0[0, :, P:] = np.eye(n)  # sensitivities with respect to the state itself
        for _ in range(50):
            # Newton on the one-step map: its fixed points are those of f (discrete) and
            # the zeros of f (continuous: every RK4 stage vanishes there).
            _, _, xn, Sn = form.evaluate(x, S0, us, sa, oa)
            r = (xn - x)[0]
            J = Sn[0, :, P:] - np.eye(n)
            try:
                step = np.linalg.solve(J, -r)
            except np.linalg.LinAlgError:
                break
            x = x + step[None]
            if np.linalg.norm(step) <= 1e-12 * (1 + np.linalg.norm(x)):
                break
        return x[0]

    @property
    def min_init_window(self) -> int:
        """Fewest samples an init window needs: the state dimension, or the longest lag."""
        check_is_fitted(self, "theta_")
        if isinstance(self.form_, LaggedForm):
            return max(self.form_.na, self.form_.nb)
        return self.n_states_

    def simulate(
        self, u: Any, *, x0: Any = None, y: Any = None, init_window: int | None = None
    ) -> IOSimulation:
        """Free-run simulation for inputs ``u`` (K, m).

        The initial state is ``x0`` (scaled coordinates), or estimated from the
        first ``init_window`` samples of ``u`` and ``y`` (`initial_state`),
        else the scaled origin (see `rest_state` for a record at rest). For the lagged form the
        simulation starts after the init window, whose outputs are the
        measured ones.
        """
        check_is_fitted(self, "theta_")
        if is_io_data(u):
            y = u.y if y is None else y
            if init_window is None:
                init_window = getattr(u, "state_initialization_window_length", None)
            u = u.u
        U = as_2d(u, "u", allow_1d=True)
        if U.shape[1] != self.n_inputs_:
            raise DataError(f"Expected {self.n_inputs_} input column(s), got {U.shape[1]}.")
        K = len(U)
        start = 0
        Y = None
        if x0 is None and init_window is not None:
            if y is None:
                raise DataError("init_window needs the measured outputs y of that window.")
            Y = as_2d(y, "y", allow_1d=True)
            if len(Y) != K:
                raise DataError(f"u has {K} samples but y has {len(Y)}.")
            x0 = self.initial_state(U, Y, int(init_window))
            if isinstance(self.form_, LaggedForm):
                start = int(init_window)  # the first simulated sample; before it, measured
        state = np.zeros(self.n_states_) if x0 is None else np.asarray(x0, dtype=float)
        if state.shape != (self.n_states_,):
            raise DataError(f"x0 must have {self.n_states_} entries, got shape {state.shape}.")
        Us = self._scale_u(U)
        ys, _, X = simulate_windows(
            self.form_, self.theta_, state[None], Us[None, start:], states=True
        )
        xs = X[0]
        yout = np.empty((K, self.n_outputs_))
        if start:
            yout[:start] = Y[:start]
        yout[start:] = ys[0] * self.y_std_ + self.y_mean_
        ok = bool(np.all(np.isfinite(yout)))
        big = np.abs(xs).max() if xs.size else 0.0
        msg = "ok" if ok else "the simulation diverged"
        return IOSimulation(np.arange(K) * self.dt_, xs, yout, ok and big < 1e12, msg)

    def predict(self, u: Any, y: Any = None, *, init_window: int | None = None) -> np.ndarray:
        """Simulated outputs (K, p): `simulate` with the state from the init window."""
        return self.simulate(u, y=y, init_window=init_window).y

    def score(self, u: Any, y: Any = None, *, init_window: int | None = None) -> float:
        """R^2 of the free-run simulation after the init window (mean over outputs)."""
        Y = as_2d(y if y is not None else u.y, "y", allow_1d=True)
        if init_window is None and is_io_data(u):
            init_window = getattr(u, "state_initialization_window_length", None)
        w = int(init_window or 0)
        sim = self.predict(u, y, init_window=init_window)
        return float(np.mean(metrics.r2(Y[w:], sim[w:])))

    # ---------------------------------------------------------------- printing
    def equations(self, precision: int = 4, tol: float = 0.0) -> str:
        """The identified equations in scaled variables, then the scaling."""
        check_is_fitted(self, "theta_")
        lines = []
        if isinstance(self.form_, LaggedForm):
            for j, nm in enumerate(self.output_names_):
                lines.append(
                    f"{nm}~[k] = " + _poly(self.coef_[j], self.feature_names_, precision, tol)
                )
        else:
            lhs = "[k+1]" if self.time == "discrete" else "'"
            arg = "[k]" if self.time == "discrete" else ""
            for i, nm in enumerate(self.state_names_):
                lines.append(
                    f"{nm}{lhs} = "
                    + _poly(self.coef_[i], _at(self.feature_names_, arg), precision, tol)
                )
            for j, nm in enumerate(self.output_names_):
                lines.append(
                    f"{nm}~{arg} = "
                    + _poly(
                        self.coef_output_[j], _at(self.output_feature_names_, arg), precision, tol
                    )
                )
        for nm, mu, sd in zip(self.input_names_, self.u_mean_, self.u_std_, strict=True):
            lines.append(f"{nm}~ = ({nm} {'-' if mu >= 0 else '+'} {abs(mu):.6g}) / {sd:.6g}")
        for nm, mu, sd in zip(self.output_names_, self.y_mean_, self.y_std_, strict=True):
            lines.append(f"{nm} = {mu:.6g} + {sd:.6g} {nm}~")
        return "\n".join(lines)


# ------------------------------------------------------------------- helpers
def _names(given: Any, k: int, stem: str, what: str) -> list[str]:
    if given is None:
        return [stem] if k == 1 else [f"{stem}{i + 1}" for i in range(k)]
    names = [str(v) for v in given]
    if len(names) != k:
        raise DataError(f"{what} has {len(names)} names for {k} column(s).")
    return names


def _at(features: list[str], arg: str) -> list[str]:
    """Append the time index to every variable of every feature name."""
    if not arg:
        return features
    return [
        " ".join(v.replace("^", arg + "^", 1) if "^" in v else v + arg for v in f.split(" "))
        if f != "1"
        else f
        for f in features
    ]


def _poly(coef: np.ndarray, names: list[str], precision: int, tol: float) -> str:
    terms = []
    for c, nm in zip(coef, names, strict=True):
        if c == 0 or abs(c) <= tol:
            continue
        sign = "-" if c < 0 else "+"
        body = f"{abs(c):.{precision}f}" + ("" if nm == "1" else f" {nm}")
        terms.append((sign, body))
    if not terms:
        return "0"
    first = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    return " ".join([first] + [f"{s} {b}" for s, b in terms[1:]])
