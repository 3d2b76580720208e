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
3. the simulation error is minimised with exact gradients: first on short
   windows started from the smoothed states, then on long windows, stopping
   early on held-out blocks of the estimation data;
4. the linear model is refined the same way (and, on data-poor fits, the Taylor
   basis with Tikhonov regularisation), and the fit returns whichever candidate
   passes the stress test and simulates the held-out blocks best
   (``candidates_`` keeps them all): a model that does not beat its own linear
   model there is not returned.

``structure="lagged"`` fits the lagged-output (NARX) form instead, with FROLS
term selection and the same simulation-error refinement.
"""

from __future__ import annotations

import dataclasses
import time as _time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..basis._library import n_features
from ..dynamics._scaling import Scaling
from ..dynamics._system import TaylorSystem
from ..exceptions import DataError
from ..files._modelfile import ModelFileMixin
from ..reporting import metrics
from ..simulation._record import IOSimulation, Record, as_records, is_io_data
from ..simulation._sums import dask_client, run_location
from ..utils._params import ParamsMixin
from ..utils._validation import as_2d, check_is_fitted, check_names
from ._budget import out_of_time
from ._file import io_section, read_io_model
from ._floor import check_floor
from ._given import check_given, init_given
from ._init import init_state
from ._lagged import init_lagged
from ._predict import predict_k_step
from ._present import IOPresentMixin
from ._prune import prune_choice
from ._scales import check_distinct, spread
from ._select import refine_and_select, sibling
from ._settings import check_settings
from ._stages import check_optimiser_budget, split_records
from ._uncertainty import parameter_uncertainty
from ._whole import fit_whole

__all__ = ["TaylorIOModel"]


class TaylorIOModel(IOPresentMixin, ModelFileMixin, ParamsMixin):
    """Nonlinear state-space model with latent states, identified from inputs and outputs.

    ``x[k+1] = f(x[k], u[k])`` (``time="discrete"``) or ``x' = f(x, u)``
    (``"continuous"``) and ``y = g(x, u)``, each ``f_i``, ``g_j`` a linear part
    plus the Taylor terms of ``degrees`` over ``[x, u]`` (the paper's basis).
    Inputs and outputs are scaled to zero mean and unit deviation inside;
    ``equations()`` says how.

    Parameters
    ----------
    n_states : int or "auto", default "auto"
        State dimension; ``"auto"``: the subspace models' choice (the smallest order
        within 5 % of the best on held-out data), or the next order if, both refined as
        linear and (data allowing) Taylor models, its best halves the held-out error.
    degrees : sequence of int, default (1, 2, 3)
        Degrees of the Taylor terms of ``f``, as for `TaylorModel`: ``(1,)`` is the linear
        model, ``(1, 2, 3)`` adds every quadratic and cubic monomial. 1 must be listed (the
        old ``(2, 3)`` is read as ``(1, 2, 3)`` with a `FutureWarning`, for this version).
    structure : {"auto", "state", "lagged"}, default "auto"
        ``"lagged"``: ``y[k] = f(y[k-1..k-na], u[k-d..k-nb])`` (polynomial NARX),
        with ``lags=(na, nb)`` and FROLS term selection. ``"auto"``: the state form,
        and, where it does not beat its floor with the order left to the fit, the
        lagged form too, returned if a tenth better (`taylorid.latent._forms`).
    lags : (int, int), default (4, 4)
        Output and input lags of the lagged form.
    feedthrough : bool, default True
        ``u[k]`` enters ``g`` (the state form's ``D`` and its Taylor terms) or
        the lagged form's regressors.
    nonlinear_output : "auto" or bool, default "auto"
        Taylor terms in ``g`` as well as in ``f`` (state form); ``"auto"``: tried where the
        linear model explains less than half of the output (an output even in the states,
        a direction-blind sensor), kept if they win (``diagnostics_["output_map"]``).
    term_selection : {"frols", None}, default "frols"
        Lagged form only: choose the terms by FROLS and AIC.
    include_bias : bool, default True
        Constant terms in ``f`` and ``g`` (off in `TaylorModel`): the data are centred
        here, so a polynomial about the physical zero has a constant about their means.
    extra_terms : sequence of Term, optional
        Named terms beside the monomials of ``f`` (friction: ``Term("tanh", j, eps)``),
        over ``[x, u]`` in scaled coordinates (state form) or over the lagged
        regressors (lagged form). Any registered kind (`register_term_kind`).
    branches : "auto", sequence of str or None, default "auto"
        State form: candidates with branches ``W h(V'[x, u] + b)`` on learned directions
        (`BranchedStructure`; ``"auto"``: tanh ones; ``("softplus",) * 3`` the hinges of
        hard saturations), kept if they win on held-out data.
    hysteresis : "auto" or bool, default "auto"
        State form: candidates with a Bouc-Wen hysteresis state (`HystereticStructure`),
        kept if they win on held-out data; ``"auto"`` is True in the state form.
    prune : bool, default True
        Remove the winner's negligible terms (nonlinear Taylor coefficients, whole
        branches): those whose removal, the others refitted, raises the estimation
        error by 1 % in all (Optimal Brain Surgeon), kept only if the pruned model,
        refined again, is within 1 % of the winner on held-out data
        (``diagnostics_["pruning"]``; the pruned terms are fixed at zero).
    time : {"discrete", "continuous"}
        Continuous time integrates ``f`` by RK4 on the sample grid, input held.
    substeps : int, default 1
        RK4 steps per sample interval (continuous time).
    block_rows : int, optional
        Block rows (the past and future horizon) of the subspace step; by default
        ``h = max(10, 2 n)``, ``2 h``, ``4 h`` are tried, the best linear model on
        held-out data decides. (Older versions named it ``horizon``; ``predict``'s ``horizon``
        is the k-step prediction's.)
    window : int, optional
        Short windows' length (default from the settling time); long ones are 8 times it.
    max_iter : int, default 100
        Levenberg-Marquardt iterations at most, per stage.
    patience : int, default 10
        Iterations without a better held-out error before stopping.
    validation_fraction : float, default 0.2
        The share of each estimation record held out, in two blocks of half that
        each (the tail and one interior block), for early stopping and for the
        order, initialisation and candidate choices.
    max_order : int or "auto", default "auto"
        The largest order ``n_states="auto"`` tries; ``"auto"``: 12, doubled while the
        order chosen is in the upper half of those tried (up to 40 and the data's).
    stress_factor : float or None, default 1.25
        The model returned must not escape on its estimation records with the input
        scaled by this factor (``diagnostics_["stress_test"]``); ``None`` skips it.
    time_budget : float or None, default None
        Seconds the fit may spend on what it can do without (`taylorid.latent._budget`:
        the next order, each round, the later candidates, pruning, the standard errors,
        higher orders, the lagged form), in that order; what it skipped is in
        ``diagnostics_["time_budget"]``, with a `BudgetWarning`. None: no limit.

    Attributes
    ----------
    coef_ : ndarray
        State-equation coefficients ``F`` (n, Lf) over ``feature_names_``.
    coef_output_ : ndarray
        Output-equation coefficients ``G`` (p, Lg) over ``output_feature_names_``.
    linear_ : LinearStateSpace
        The subspace model the fit started from (scaled coordinates).
    diagnostics_ : dict
        Order, start, each candidate's stages (``"candidates"``); ``"selection"``: why.
    candidates_ : dict of str to TaylorIOModel
        Each refined candidate as a fitted model: ``"linear"``, ``"taylor"``
        (``degrees``), ridge, lower-degree and branched ones. The model is the one with
        the lowest held-out error, never worse there than ``candidates_["linear"]``.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> u = 0.3 * rng.normal(size=(3000, 1))
    >>> x, y = np.zeros(2), np.empty(3000)
    >>> for k in range(3000):  # a spring with a cubic, its position logged
    ...     y[k], x = x[0], np.array([0.8 * x[0] + 0.3 * x[1],
    ...                               -0.3 * x[0] + 0.8 * x[1] + u[k, 0] - 0.1 * x[0] ** 3])
    >>> model = TaylorIOModel(n_states=2, degrees=(1, 3), max_iter=30).fit(u, y)
    >>> sim = model.predict(u[2000:], y[2000:], init_window=10)
    >>> bool(metrics.nrmse(y[2010:, None], sim[10:])[0] < 0.01)
    True
    """

    file_kind = "io"
    section_writer = staticmethod(io_section)

    def __init__(
        self,
        n_states: int | str = "auto",
        degrees: Sequence[int] = (1, 2, 3),
        *,
        structure: str = "auto",
        lags: tuple[int, int] = (4, 4),
        feedthrough: bool = True,
        nonlinear_output: bool | str = "auto",
        term_selection: str | None = "frols",
        include_bias: bool = True,
        extra_terms: Sequence[Any] | None = None,
        branches: str | Sequence[str] | None = "auto",
        hysteresis: bool | str = "auto",
        prune: bool = True,
        time: str = "discrete",
        substeps: int = 1,
        block_rows: int | None = None,
        window: int | None = None,
        max_iter: int = 100,
        patience: int = 10,
        validation_fraction: float = 0.2,
        max_order: int | str = "auto",
        stress_factor: float | None = 1.25,
        time_budget: float | None = None,
    ) -> None:
        self.n_states = n_states
        self.degrees = degrees
        self.structure = structure
        self.lags = lags
        self.feedthrough = feedthrough
        self.nonlinear_output = nonlinear_output
        self.term_selection = term_selection
        self.include_bias = include_bias
        self.extra_terms = extra_terms
        self.branches = branches
        self.hysteresis = hysteresis
        self.prune = prune
        self.time = time
        self.substeps = substeps
        self.block_rows = block_rows
        self.window = window
        self.max_iter = max_iter
        self.patience = patience
        self.validation_fraction = validation_fraction
        self.max_order = max_order
        self.stress_factor = stress_factor
        self.time_budget = time_budget

    # ------------------------------------------------------------------ fitting
    def fit(
        self,
        u: Any,
        y: Any = None,
        *,
        dt: float | None = None,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        init_system: TaylorSystem | None = None,
        progress: Any = None,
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
            Names for ``equations()`` and the model file.
        init_system : TaylorSystem, optional
            A system to refine instead of starting from subspace identification (as
            MATLAB's ``pem(data, init_sys)``): its structure, any registered kind (a
            user's own, `register_structure`), its parameters as the start, its scaling
            and names. Only the refinement by simulation error runs; ``degrees``,
            ``branches``, ``hysteresis`` and ``prune`` do not apply.
        progress : bool or callable, optional
            ``True`` prints a line a stage on standard error; a callable gets each
            event as a dict (`taylorid.utils._progress`). Default: silent.

        Notes
        -----
        Dask arrays under an active ``dask.distributed`` client run the stages' windows
        on its workers (``diagnostics_["window_sums"]``); the model is the in-process
        one to rounding. A record longer than 200,000 estimation samples starts from
        its first 200,000 (``diagnostics_["start_samples"]``), its short stage 32,768
        window samples spread over it, in the client; the long stage fits every one.
        """
        args = {"dt": dt, "input_names": input_names, "output_names": output_names}
        fit_whole(self, u, y, init_system, args, progress)
        return self

    def _fit_once(self, u: Any, y: Any, init_system: Any = None, **args: Any) -> None:
        """One fit at the order the order search chooses (or the one given); ``args`` are
        `fit`'s ``dt``, ``input_names``, ``output_names`` (and ``internal``: `_internal`)."""
        dt, input_names, output_names = args["dt"], args["input_names"], args["output_names"]
        t_start = _time.perf_counter()
        settings = check_settings(self, internal=bool(args.get("internal")))
        client = dask_client(u, y)
        for what, given in (("input", input_names), ("output", output_names)):
            if given is not None:  # checked before the data, whose messages name them
                check_names([str(v) for v in given], what)
        self.degrees_ = settings.degrees
        records, dt = as_records(u, y, dt, input_names=input_names, output_names=output_names)
        if self.time == "continuous" and dt is None:
            raise DataError("time='continuous' needs the sample time: fit(u, y, dt=...).")
        self.dt_ = float(dt) if dt is not None else 1.0
        self._set_names(records, input_names, output_names)
        self._set_scaling(records)
        if init_system is not None:
            given = check_given(init_system, self.n_inputs_, self.n_outputs_)
            self.scaling_, self.dt_ = given.scaling, float(given.dt or self.dt_)
            self.input_names_, self.output_names_ = given.input_names, given.output_names
            settings = dataclasses.replace(settings, branches=(), hysteresis=False, prune=False)
        scaled = [  # the one shape of a record inside the fit, from here to the windows
            Record(u=self._scale_u(r.u), y=self._scale_y(r.y), span=slice(0, r.n_samples), source=i)
            for i, r in enumerate(records)
        ]
        est, held = split_records(scaled, settings.validation_fraction)
        settings = settings.bound_to(self.n_inputs_, self.n_outputs_, self.dt_, client)
        _early_budget(settings, sum(e.n_samples for e in est))
        diag: dict[str, Any] = {"window_sums": run_location(client)}
        if init_system is not None:
            candidates, plan = init_given(settings, given, scaled, est, held, diag)
            if given.linear is not None:
                self.linear_ = given.linear
        elif settings.structure == "lagged":
            candidates, plan = init_lagged(settings, scaled, est, held, diag)
        else:
            candidates, plan, self.linear_ = init_state(settings, scaled, est, held, diag)
        diag["initialisation_seconds"] = _time.perf_counter() - t_start
        choice = prune_choice(settings, refine_and_select(settings, candidates, plan, diag), diag)
        check_floor(plan, choice.form, choice.theta, scaled, est, held, diag)
        self._set_fitted(choice.form, choice.theta, diag, _time.perf_counter() - t_start)
        diag["uncertainty"] = (
            {"stderr": None, "reason": "the time budget was spent before them"}
            if out_of_time("the standard errors")
            else parameter_uncertainty(self.system_, est, diag.get("effective_parameters"))
        )
        diag["fit_seconds"] = _time.perf_counter() - t_start  # the standard errors' pass too
        self.candidates_ = {
            name: sibling(self, name, form, theta) for name, (form, theta) in choice.refined.items()
        }

    def _set_names(self, records: list, input_names: Any, output_names: Any) -> None:
        m, p = records[0].u.shape[1], records[0].y.shape[1]
        self.n_inputs_, self.n_outputs_ = m, p
        input_names = records[0].input_names if input_names is None else input_names
        output_names = records[0].output_names if output_names is None else output_names
        self.input_names_ = _names(input_names, m, "u", "input_names")
        self.output_names_ = _names(output_names, p, "y", "output_names")

    def _set_scaling(self, records: list) -> None:
        U = np.vstack([r.u for r in records])
        Y = np.vstack([r.y for r in records])
        u_mean, u_std = spread(U, self.input_names_, "Input")
        y_mean, y_std = spread(Y, self.output_names_, "Output")
        check_distinct(U, Y, self.input_names_, self.output_names_)
        self.scaling_ = Scaling(u_mean, u_std, y_mean, y_std)

    # the scaling's vectors, under the names of the estimator's attributes
    u_mean_ = property(lambda self: self.scaling_.u_offset)
    u_std_ = property(lambda self: self.scaling_.u_scale)
    y_mean_ = property(lambda self: self.scaling_.y_offset)
    y_std_ = property(lambda self: self.scaling_.y_scale)

    def _scale_u(self, U: np.ndarray) -> np.ndarray:
        return self.scaling_.scale_u(U)

    def _scale_y(self, Y: np.ndarray) -> np.ndarray:
        return self.scaling_.scale_y(Y)

    @classmethod
    def from_system(cls, system: TaylorSystem, **params: Any) -> TaylorIOModel:
        """A fitted estimator around ``system``: what a format-3 file holds, or a system
        built by hand (``params`` are the estimator's; the structure's own kind is kept)."""
        model = cls(**params)
        check_settings(model)
        model.dt_ = float(system.dt or 1.0)
        model.input_names_, model.output_names_ = (
            list(system.input_names),
            list(system.output_names),
        )
        model.n_inputs_, model.n_outputs_ = system.n_inputs, system.n_outputs
        model.scaling_ = system.scaling
        if system.linear is not None:
            model.linear_ = system.linear
        model._adopt(system, {})
        model.provenance_ = {}
        return model

    @classmethod
    def from_dict(cls, section: Any, where: str = "model") -> TaylorIOModel:
        """A fitted model from a ``model`` section, checked field by field (`to_dict`'s inverse).

        Format 3 (``params`` and ``system``) and format 2 (the fit's fields) sections.
        """
        return read_io_model(cls, section, where)

    def _set_fitted(self, form, theta, diag, seconds) -> None:
        diag["fit_seconds"] = seconds
        system = TaylorSystem(
            form, theta, input_names=self.input_names_, output_names=self.output_names_,
            state_names=form.state_names(self._y_sym(), self._u_sym()), time=self.time,
            dt=self.dt_, scaling=self.scaling_, linear=getattr(self, "linear_", None),
            substeps=int(self.substeps),
        )  # fmt: skip
        self._adopt(system, diag)

    def _adopt(self, system: TaylorSystem, diag: dict) -> None:
        """Every fitted attribute from ``system``: the structure, its coefficients, names."""
        form, theta = system.structure, system.theta
        self.form_, self.theta_ = form, theta
        self.n_states_ = form.n
        self.state_names_ = list(system.state_names)
        bases = {id(row[2]): row[2] for row in form.equation_rows(theta)}  # f's and g's
        self.degrees_ = tuple(sorted({int(d) for b in bases.values() for d in b.degrees_} - {0}))
        self.coef_, self.coef_output_ = form.coefficient_matrices(theta)
        self.feature_names_, self.output_feature_names_ = form.feature_names(
            self.state_names_, self._u_sym(), self._y_sym()
        )
        diag["n_parameters"] = int(form.n_params)
        self.diagnostics_ = diag
        self._system = system

    @property
    def system_(self) -> TaylorSystem:
        """The fitted dynamics as a `TaylorSystem` (user units in, user units out)."""
        check_is_fitted(self, "theta_")
        return self._system

    def _u_sym(self) -> list[str]:
        return [f"{nm}~" for nm in self.input_names_]

    def _y_sym(self) -> list[str]:
        return [f"{nm}~" for nm in self.output_names_]

    # ------------------------------------------------------------- prediction
    def initial_state(self, u: Any, y: Any, init_window: int) -> np.ndarray:
        """The state at sample 0 that best explains the first ``init_window`` samples.

        In scaled coordinates: the system's initial-state estimator
        (`TaylorSystem.initial_state`): the linear model's smoother, then Gauss-Newton on
        the model's own outputs; for the lagged form, the lags read from the window.
        """
        return self.system_.initial_state(u, y, init_window)

    def rest_state(self, u: Any = None) -> np.ndarray:
        """The equilibrium for a constant input (default zero): where a record at rest starts.

        `TaylorSystem.rest_state`: Newton on ``f(x, u) = x`` (discrete) or ``= 0``
        (continuous), exact Jacobian; lagged form: the window of constant outputs.
        """
        return self.system_.rest_state(u)

    @property
    def min_init_window(self) -> int:
        """Fewest samples an init window needs: the state dimension, or the longest lag."""
        return self.system_.min_init_window

    def simulate(
        self,
        u: Any,
        *,
        t: Any = None,
        x0: Any = None,
        y: Any = None,
        init_window: int | None = None,
    ) -> IOSimulation:
        """Free-run simulation for inputs ``u`` (K, m): `TaylorSystem.simulate`.

        The initial state is ``x0`` (scaled coordinates), or estimated from the
        first ``init_window`` samples of ``u`` and ``y`` (`initial_state`),
        else the scaled origin (see `rest_state` for a record at rest). For the lagged form the
        simulation starts after the init window, whose outputs are the
        measured ones.
        """
        check_is_fitted(self, "theta_")
        u, y, init_window = _unpack(u, y, init_window)
        return self.system_.simulate(u, t=t, x0=x0, y=y, init_window=init_window)

    def predict(
        self,
        u: Any,
        y: Any = None,
        *,
        init_window: int | None = None,
        horizon: int | None = None,
    ) -> np.ndarray:
        """Outputs (K, p): the free run, or predicted ``horizon`` samples ahead.

        Without ``horizon``: `simulate` with the state from the init window (what
        MATLAB's ``compare(data, sys)`` shows). With ``horizon=K``: ``yhat[t]``
        from the measured ``y`` up to ``t - K`` (``compare(data, sys, K)``); 1 is
        one-step-ahead prediction; a tuple of horizons gives ``{horizon: outputs}``
        from one pass of the filter. The state comes from the model's own observer,
        an extended Kalman filter on the exact Jacobians with the noise
        covariances of the fit's linear model (scaled coordinates); the lagged
        form reads its state from the measured window.

        Examples
        --------
        >>> rng = np.random.default_rng(0)
        >>> u = 0.3 * rng.normal(size=1500); x = np.zeros(2); y = np.empty(1500)
        >>> for k in range(1500):
        ...     y[k] = x[0]
        ...     x = np.array([0.8 * x[0] + 0.3 * x[1], -0.3 * x[0] + 0.8 * x[1] + u[k]])
        >>> m = TaylorIOModel(n_states=2, degrees=(1,), max_iter=5).fit(u[:1000], y[:1000])
        >>> yhat = m.predict(u[1000:], y[1000:], horizon=5)
        >>> bool(metrics.nrmse(y[1010:, None], yhat[10:])[0] < 1e-3)
        True
        """
        if horizon is None:
            return self.simulate(u, y=y, init_window=init_window).y
        check_is_fitted(self, "theta_")
        u, y, init_window = _unpack(u, y, init_window)
        return predict_k_step(self, u, y, init_window, horizon)

    def score(self, u: Any, y: Any = None, *, init_window: int | None = None) -> float:
        """R^2 of the free-run simulation after the init window (mean over outputs)."""
        u, y, init_window = _unpack(u, y, init_window)
        if y is None:
            raise DataError("score needs the measured outputs: score(u, y), or a record with y.")
        Y = as_2d(y, "y", allow_1d=True, names=self.output_names_)
        w = int(init_window or 0)
        sim = self.predict(u, y, init_window=init_window)
        return float(np.mean(metrics.r2(Y[w:], sim[w:])))


# ------------------------------------------------------------------- helpers
def _early_budget(s: Any, n_samples: int) -> None:
    """The optimiser's memory for the smallest model these settings allow, before any work.

    Windows overlap by their burn-in, so they hold at most about twice the
    estimation samples; the exact figure is checked again before each stage.
    """
    m, p = s.n_inputs, s.n_outputs
    extra = len(s.extra_terms)
    if s.structure == "lagged":
        na, nb = s.lags
        n = na * p + nb * m
        P = p * (n_features(n, s.degrees, include_bias=s.include_bias) + extra)
    else:
        n = 1 if s.n_states == "auto" else int(s.n_states)
        Lf = n_features(n + m, s.degrees, include_bias=s.include_bias) + extra
        g_degrees = s.degrees if s.nonlinear_output else (1,)
        Lg = n_features(n + (m if s.feedthrough else 0), g_degrees, include_bias=s.include_bias)
        P = n * Lf + p * Lg
    check_optimiser_budget(2 * max(n_samples // 256, 1), 256, n, m, p, P)


def _unpack(u: Any, y: Any, init_window: Any) -> tuple[Any, Any, int | None]:
    """``u``, ``y`` and the init window from arrays, a `Record` or ``Input_output_data``.

    The init window must be a whole number of samples (``4.7`` is refused, not
    read as 4); a record's own window is the default.
    """
    if isinstance(u, Record) or is_io_data(u):
        rec = u if isinstance(u, Record) else Record.from_data(u)
        y = rec.y if y is None else y
        init_window = rec.init_window if init_window is None else init_window
        u = rec.u if rec.u is not None else np.zeros((rec.n_samples, 0))
    if init_window is not None and (
        isinstance(init_window, bool)
        or not isinstance(init_window, int | np.integer)
        or init_window < 0
    ):
        raise DataError(
            f"init_window must be a whole number of samples (0 or more), got {init_window!r}."
        )
    return u, y, None if init_window is None else int(init_window)


def _names(given: Any, k: int, stem: str, what: str) -> list[str]:
    if given is None:
        return [stem] if k == 1 else [f"{stem}{i + 1}" for i in range(k)]
    names = [str(v) for v in given]
    if len(names) != k:
        raise DataError(f"{what} has {len(names)} names for {k} column(s).")
    return check_names(names, what.removesuffix("_names"))
