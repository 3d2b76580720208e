"""`TaylorModel`: the estimator for measured states, ``x' = f(x, u)``, ``y = g(x, u)``.

`fit` reads as the pipeline: collect the experiments (`taylorid.trajectories`),
let the formulation turn them into regression pieces
(`taylorid.formulations`), make a block source of the basis rows
(`taylorid.sources`), solve it (`taylorid.solvers`), and set the fitted
state in one place. Dask arrays and re-readable chunks are other block
sources on the same path. Printing is `taylorid.printing`'s, assessment
`taylorid.assessment`'s, the model file `taylorid.statefile`'s.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..basis._library import ActiveBasis, MonomialLibrary, term_support
from ..differentiation._estimators import Differentiator, get_differentiator
from ..dynamics._system import TaylorSystem
from ..exceptions import DataError
from ..files._modelfile import ModelFileMixin
from ..reporting import metrics
from ..reporting._printing import EquationsMixin
from ..reporting._validation import ValidationReport, validate_states
from ..simulation._record import SimulationResult
from ..solvers._fitting import solve_equations
from ..solvers._solvers import LeastSquares, Solver, get_solver
from ..utils._optional import is_dask
from ..utils._params import ParamsMixin, clone
from ..utils._validation import (
    as_2d,
    check_is_fitted,
    check_names,
    column_names,
    positive_int,
)
from ._file import state_parts, state_section
from ._formulations import Formulation, formulation_for
from ._sources import (
    chunk_source,
    dask_inputs,
    dask_source,
    first_chunk,
    output_source,
    piece_source,
    theta_gram,
)
from ._system import cached_system
from ._trajectories import collect, state_input_point, state_input_rows

__all__ = ["TaylorModel", "ValidationReport"]


def _too_few(n_rows: int, L: int) -> DataError:
    return DataError(
        f"Too few samples: {n_rows} usable samples for L = {L} unknown coefficients per "
        f"equation. At least {L} are needed (more for least squares); use fewer degrees or "
        f"more data."
    )


def _abs_max(arrays: Sequence[np.ndarray], step: int = 1 << 16) -> np.ndarray:
    """Column-wise max |a| over several arrays, in row blocks (no full-size temporaries).

    A few columns reduced along axis 0 run element by element in NumPy; the
    block is viewed as ``k`` rows side by side (``k * n >= 64`` columns) so
    the reduction runs over wide rows, about five times faster.
    """
    n = arrays[0].shape[1]
    out = np.zeros(n)
    k = max(1, 64 // max(n, 1))
    for a in arrays:
        for s in range(0, a.shape[0], step):
            blk = np.abs(a[s : s + step])
            m = blk.shape[0] // k * k
            if m:
                wide = blk[:m].reshape(m // k, k * n).max(axis=0)
                np.maximum(out, wide.reshape(k, n).max(axis=0), out=out)
            if m < blk.shape[0]:
                np.maximum(out, blk[m:].max(axis=0), out=out)
    return out


def _raw_abs_max(x: Any, *_: Any) -> np.ndarray:
    """Largest ``|x|`` per column of a task's raw state block (the rest are ignored)."""
    return _abs_max([np.asarray(x, dtype=np.float64)])


class TaylorModel(ModelFileMixin, EquationsMixin, ParamsMixin):
    """Nonlinear state-space model ``x' = f(x, u)``, ``y = g(x, u)`` with Taylor-polynomial f, g.

    Each ``f_i`` and ``g_j`` is ``[z^[k1] z^[k2] ...] @ theta`` over
    ``z = [x, u]`` (the paper's eq. 2), plus optional extra terms.

    Parameters
    ----------
    degrees : sequence of int, default (1, 3)
        Degrees of the monomial blocks; see `MonomialLibrary`.
    include_bias : bool, default False
        Include the constant term.
    extra_terms : sequence, optional
        Extra basis functions (`Term` objects or ``(name, callable)`` pairs).
    solver : Solver or str, optional
        `LeastSquares` (default), `ExactSolver` (the paper's square system),
        `Ridge`, `STLSQ`, or a registry name.
    differentiation : Differentiator or str, optional
        How to estimate ``x'`` from ``x`` and ``t`` when ``x_dot`` is not given:
        a `taylorid.differentiation` estimator or its name (``"fd"``, ``"savgol"``,
        ``"spline"``, ``"whittaker"``, ``"kalman"``). Default ``"auto"``: the
        smoothing is chosen from the data's estimated noise level (none for
        noise-free data).
    time : {"continuous", "discrete"}
        ``"discrete"`` regresses ``x[k+1]`` on the basis at ``k`` (a
        polynomial state-space map).
    formulation : {"derivative", "integral"}
        ``"integral"`` (weak form) avoids differentiating: it regresses
        ``x(t_j + w h) - x(t_j)`` on the integral of the basis over the same
        window, which is far more robust to measurement noise.
    window : int
        Window length in samples for the integral formulation.
    quadrature : {"trapezoid", "simpson"}
        Quadrature of the basis over each window.
    smooth_states : bool, default True
        When derivatives are estimated by a smoothing estimator, evaluate the
        basis on its smoothed states too (fewer errors in the regressors).
    keep_terms, drop_terms : "odd", "even" or list of str, optional
        Symmetry constraints: keep only monomials of odd (or even) total
        degree, or keep/drop the named terms (names as in ``feature_names_``).

    Attributes
    ----------
    coef_ : ndarray (n_states, L)
        Coefficients of the state equations, columns in basis order.
    coef_output_ : ndarray (n_outputs, L) or None
        Coefficients of the output equation (eq. 10), if ``y`` was given.
    coef_stderr_ : ndarray (n_states, L) or None
        Standard errors of ``coef_`` from the least-squares covariance.
    feature_names_ : list of str
        Names of the basis columns.
    powers_ : ndarray (n_monomials, n_states + n_inputs)
        Exponents of the monomial columns over ``[x, u]``.
    diagnostics_ : dict
        The solver's figures: rank, cond, residual norms, ``log10_abs_det``...

    Examples
    --------
    >>> t = np.linspace(0, 10, 2001)
    >>> x = np.column_stack([np.sin(t), np.cos(t)])
    >>> model = TaylorModel(degrees=(1,)).fit(x, t=t)
    >>> print(model.equations(precision=3, tol=1e-6))
    x1' = 1.000 x2
    x2' = -1.000 x1
    """

    file_kind = "state"
    section_writer = staticmethod(state_section)
    section_reader = staticmethod(state_parts)

    def __init__(
        self,
        degrees: Sequence[int] | int = (1, 3),
        *,
        include_bias: bool = False,
        extra_terms: Sequence[Any] | None = None,
        solver: Solver | str | None = None,
        differentiation: Differentiator | str | None = None,
        time: str = "continuous",
        formulation: str = "derivative",
        window: int = 20,
        quadrature: str = "trapezoid",
        keep_terms: Any = None,
        drop_terms: Any = None,
        smooth_states: bool = True,
    ) -> None:
        self.degrees = degrees
        self.include_bias = include_bias
        self.extra_terms = extra_terms
        self.solver = solver
        self.differentiation = differentiation
        self.time = time
        self.formulation = formulation
        self.window = window
        self.quadrature = quadrature
        self.keep_terms = keep_terms
        self.drop_terms = drop_terms
        self.smooth_states = smooth_states

    # ----------------------------------------------------------------- fitting
    def fit(
        self,
        x: Any,
        u: Any = None,
        x_dot: Any = None,
        t: Any = None,
        y: Any = None,
        *,
        state_names: Sequence[str] | None = None,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        differentiation: Any = "__default__",
        chunk_size: int | None = None,
    ) -> TaylorModel:
        """Fit the coefficients.

        Parameters
        ----------
        x : array (N, n) or DataFrame, or a list of them (several experiments)
            Measured states, time along axis 0.
        u : array (N, m) or (N,), optional
            Inputs.
        x_dot : array (N, n), optional
            Measured derivatives. If omitted they are estimated from ``t``.
        t : array (N,) or float, optional
            Sample times, or the sampling interval.
        y : array (N, q) or (N,), optional
            Outputs, to fit the output equation ``y = g(x, u)``.
        state_names, input_names, output_names : sequence of str, optional
            Names; by default DataFrame column names or ``x1..``, ``u1..``, ``y1..``.
        differentiation : optional
            Overrides the ``differentiation`` parameter for this call (``None``
            forces the default estimator).
        chunk_size : int, optional
            Rows per block of the least-squares passes (default 65,536). The
            basis is built block by block and never held whole, so memory is
            ``O(chunk_size x L)`` beyond the data.

        Dask arrays (or dask dataframes) for ``x``, ``u``, ``x_dot``, ``y`` are
        reduced block by block on the active Dask scheduler; see `fit_dask`.

        Several experiments are passed as lists; their ends are never joined.
        """
        names_kw = {"state_names": state_names, "input_names": input_names}
        names_kw["output_names"] = output_names
        if is_dask(x):
            return self.fit_dask(x, u, x_dot=x_dot, t=t, y=y, **names_kw)
        form = self._formulation()
        trajs, names = collect(x, u, x_dot, t, y, *names_kw.values())
        basis = self._set_basis(names)
        L = basis.n_columns
        solver = self._solver(chunk_size)
        chunk = positive_int(getattr(solver, "chunk_size", 65_536), "LeastSquares.chunk_size")
        spec = self.differentiation if differentiation == "__default__" else differentiation
        differ = get_differentiator(spec) if form.time == "continuous" else None
        pieces, trimmed = form.pieces(trajs, differ, self.smooth_states, basis)
        n_rows = sum(p.n_rows for p in pieces)
        if n_rows < L:
            raise _too_few(n_rows, L)
        with_y = form.joint_output
        source = piece_source(pieces, basis, chunk, with_y=with_y)
        outputs = output_source(pieces, basis, chunk) if self.n_outputs_ and not with_y else None
        stats = None if with_y else theta_gram(pieces, basis, chunk)
        self._solve(solver, source, outputs, stats, differ)
        self.diagnostics_.update(n_trajectories=len(trajs), n_samples_trimmed=trimmed)
        self.state_scale_ = _abs_max([tr.x for tr in trajs])
        return self

    def _formulation(self) -> Formulation:
        return formulation_for(self.time, self.formulation, self.window, self.quadrature)

    def _solver(self, chunk_size: int | None = None) -> Solver:
        solver = LeastSquares() if self.solver is None else clone(get_solver(self.solver))
        if chunk_size is not None:
            if not isinstance(solver, LeastSquares):
                raise ValueError("chunk_size applies to the LeastSquares solver only.")
            solver.set_params(chunk_size=positive_int(chunk_size, "chunk_size"))
        return solver

    def _set_basis(self, names: tuple[list[str], list[str], list[str]]) -> ActiveBasis:
        """Names, dimensions, ``library_`` and ``support_`` for the variables ``names``.

        Every name is checked here, where it is set (`check_names`): a model is
        never fitted with a name its file could not hold.
        """
        for what, nm in zip(("state", "input", "output"), names, strict=True):
            check_names(nm, what)
        self.state_names_, self.input_names_, self.output_names_ = names
        n, m, q = (len(v) for v in names)
        self.n_states_, self.n_inputs_, self.n_outputs_ = n, m, q
        self.n_features_in_ = n + m
        library = MonomialLibrary(self.degrees, self.include_bias, self.extra_terms).build(n + m)
        self.library_ = library
        self.support_ = term_support(library, names[0] + names[1], self.keep_terms, self.drop_terms)
        return ActiveBasis(library, self.support_)

    def _solve(
        self,
        solver: Solver,
        source: Any,
        outputs: Any,
        stats: tuple[np.ndarray, int] | None,
        differ: Differentiator | None,
    ) -> None:
        """Solve over the block sources (`solve_equations`); set the fitted state in one place."""
        n, q = self.n_states_, self.n_outputs_
        fitted = solve_equations(solver, source, outputs, stats, n, q, int(self.support_.sum()))
        lib, support = self.library_, self.support_
        self.solver_, self.differentiation_ = solver, differ
        self.powers_ = lib.powers_[support[: lib.powers_.shape[0]]]
        all_names = lib.get_feature_names(self.state_names_ + self.input_names_)
        self.feature_names_ = [nm for nm, keep in zip(all_names, support, strict=True) if keep]
        self.coef_, self.coef_output_ = fitted.coef, fitted.coef_output
        self.coef_stderr_, self.coef_output_stderr_ = fitted.stderr, fitted.stderr_output
        self.column_rms_, self.target_rms_ = fitted.column_rms, fitted.target_rms
        diag = fitted.diagnostics
        diag.update(n_states=n, n_inputs=self.n_inputs_, n_outputs=q, formulation=self.formulation)
        self.diagnostics_ = diag

    def fit_dask(
        self,
        x: Any,
        u: Any = None,
        x_dot: Any = None,
        t: Any = None,
        y: Any = None,
        *,
        state_names: Sequence[str] | None = None,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
    ) -> TaylorModel:
        """Fit from Dask arrays or dataframes, reducing per-block factors as a tree.

        Each row chunk of ``x`` (with the matching rows of ``u``, ``x_dot``,
        ``y``) builds its own basis block on a worker; the Gram matrices (or,
        for ill-conditioned data, the QR triangles) are combined pairwise on
        whatever Dask scheduler is active: threads, processes, or a
        ``dask.distributed`` cluster. Least squares only. Derivatives are
        ``x_dot``, or central differences from a scalar sampling interval
        ``t`` (``dask.array.gradient``), or ``time="discrete"``.
        """
        form = self._formulation()
        if form.name == "integral":
            raise ValueError("fit_dask supports formulation='derivative' only.")
        solver = self._solver()
        if not isinstance(solver, LeastSquares):
            raise ValueError("fit_dask supports the LeastSquares solver only.")
        X, U, T, Y = dask_inputs(x, u, x_dot, t, y, discrete=form.time == "discrete")
        names = _names(
            (state_names, x, X, "x"), (input_names, u, U, "u"), (output_names, y, Y, "y")
        )
        basis = self._set_basis(names)
        source, n_blocks = dask_source(X, U, T, Y, basis)
        source.raw_stat = (_raw_abs_max, np.maximum)  # the state scale, in the same tasks
        differ = get_differentiator("fd") if form.time == "continuous" else None
        self._solve(solver, source, None, None, differ)
        self.diagnostics_.update(n_trajectories=1, n_samples_trimmed=0, n_blocks=n_blocks)
        self.state_scale_ = np.asarray(source.raw_stat_result)
        return self

    def fit_stream(
        self,
        chunks: Any,
        *,
        state_names: Sequence[str] | None = None,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
    ) -> TaylorModel:
        """Fit from chunks that are read on demand and never held together.

        Parameters
        ----------
        chunks : callable
            ``chunks()`` returns an iterator of ``(x, u, x_dot)`` or
            ``(x, u, x_dot, y)`` row blocks (``u``/``y`` may be None). It is
            called once per least-squares pass (one to three passes), so it
            must be re-startable: re-open the file, re-read the row groups.
            `parquet_chunks` makes such a callable from a Parquet file.

        Continuous time with measured or precomputed derivatives, least
        squares only; memory is one block per thread.
        """
        x0, u0, y0 = first_chunk(chunks)
        given = (state_names, None, x0, "x"), (input_names, None, u0, "u")
        names = _names(*given, (output_names, None, y0, "y"))
        basis = self._set_basis(names)
        solver = self._solver()
        if not isinstance(solver, LeastSquares):
            raise ValueError("fit_stream supports the LeastSquares solver only.")
        scale = np.zeros(self.n_states_)
        self._solve(solver, chunk_source(chunks, basis, names, scale), None, None, None)
        self.differentiation_ = get_differentiator("fd")
        self.diagnostics_.update(n_trajectories=1, n_samples_trimmed=0)
        self.state_scale_ = scale.copy()
        return self

    # -------------------------------------------------------------- evaluation
    @property
    def basis_(self) -> ActiveBasis:
        """The model's basis columns (`ActiveBasis` over ``library_`` and ``support_``)."""
        check_is_fitted(self)
        return ActiveBasis(self.library_, self.support_)

    def _theta(self, x: Any, u: Any) -> np.ndarray:
        """The basis columns at the checked rows ``[x, u]``."""
        return self.basis_.transform(state_input_rows(x, u, self.state_names_, self.input_names_))

    def predict(self, x: Any, u: Any = None) -> np.ndarray:
        """``f(x, u)`` at each sample: derivative estimates (N, n) (next states if discrete)."""
        return self._theta(x, u) @ self.coef_.T

    def predict_output(self, x: Any, u: Any = None) -> np.ndarray:
        """``g(x, u)`` at each sample (N, q)."""
        check_is_fitted(self)
        if self.coef_output_ is None:
            raise DataError("This model has no output equation; fit it with y=... first.")
        return self._theta(x, u) @ self.coef_output_.T

    def one_step(
        self, x: Any, u: Any = None, t: Any = None, x_dot: Any = None, *, return_rows: bool = False
    ) -> tuple[np.ndarray, ...]:
        """Measured and predicted left-hand sides on one trajectory, by the formulation.

        Derivatives (``x_dot``, or estimated from ``t`` by ``differentiation_``)
        against ``f(x, u)``; in discrete time ``x[k+1]`` against ``f(x[k], u[k])``.
        With ``return_rows``, also the indices of the samples compared (the
        rows of ``x`` and ``u`` the basis was evaluated at).
        """
        check_is_fitted(self)
        X = as_2d(x, "x", names=self.state_names_)
        U = None if u is None else as_2d(u, "u", allow_1d=True)
        measured, predicted, rows = self._formulation().one_step(self, X, U, t, x_dot)
        return (measured, predicted, rows) if return_rows else (measured, predicted)

    def score(self, x: Any, u: Any = None, x_dot: Any = None, t: Any = None) -> float:
        """R^2 of the one-step predictions (`one_step`), mean over states."""
        measured, predicted = self.one_step(x, u, t, x_dot)
        return float(np.mean(metrics.r2(measured, predicted)))

    # ------------------------------------------------------------- callables
    def f(self, t: float, x: Any, u: Any = None, params: Any = None) -> np.ndarray:
        """State equation as a plain callable ``f(t, x, u)`` for `solve_ivp` or ``control.nlsys``.

        ``x`` is one state vector (n,) or an array (N, n); `TaylorSystem.f` of ``system_``.
        """
        return self.system_.f(t, self._checked(x, u), u)

    def g(self, t: float, x: Any, u: Any = None, params: Any = None) -> np.ndarray:
        """Output equation as a plain callable ``g(t, x, u)`` (`TaylorSystem.g`)."""
        check_is_fitted(self)
        if self.coef_output_ is None:
            raise DataError("This model has no output equation; fit it with y=... first.")
        return self.system_.g(t, self._checked(x, u), u)

    def _checked(self, x: Any, u: Any) -> np.ndarray:
        """``x`` as floats, with ``[x, u]`` checked (no NaN from a missing input)."""
        check_is_fitted(self)
        x = np.asarray(x, dtype=np.float64)
        if x.ndim == 2:
            state_input_rows(x, u, self.state_names_, self.input_names_)
        else:
            state_input_point(x, u, self.n_states_, self.n_inputs_)
        return x

    # ------------------------------------------------------------- simulation
    def simulate(
        self,
        u: Any = None,
        *args: Any,
        t: Any = None,
        x0: Any = None,
        y: Any = None,
        init_window: int | None = None,
        **options: Any,
    ) -> SimulationResult:
        """Free-run simulation from ``x0`` over the times ``t`` driven by ``u``.

        The signature of `TaylorSystem.simulate` and `TaylorIOModel.simulate`; the
        former ``simulate(x0, t, u)`` still works, with a `DeprecationWarning`.

        Parameters
        ----------
        u : array (K, m), callable ``u(t)``, or None
            Input samples or function.
        t : array (K,)
            Sample times (for a discrete model, only their count matters).
        x0 : array (n,)
            Initial state (measured states: the record's first row, say).
        y, init_window : None
            For latent states only: a measured-state model starts from ``x0``.
        **options
            ``hold`` ({"cubic", "linear", "zoh"}, default "cubic": the input between
            samples, a cubic spline, straight lines or held), ``method`` (a
            ``solve_ivp`` method, default "LSODA", which handles stiff models, or
            "rk4" with ``substeps`` per sample), ``rtol`` (1e-6), ``atol`` (1e-9
            times the training state scale), ``bound`` (stop when ``|x_i|`` exceeds
            it; default 10 times the largest ``|x_i|`` in training), ``max_nfev``
            (default ``2000 * len(t)``).

        Returns
        -------
        SimulationResult
            ``t``, ``x``, ``y`` (if an output equation was fitted), ``success``, ``message``.
        """
        check_is_fitted(self)
        if args or (x0 is None and u is not None and not self.n_inputs_):
            u, t, x0 = _former_arguments(u, args, t, x0)
        if y is not None or init_window is not None:
            raise DataError(
                "A measured-state model starts from its measured state x0; y and init_window "
                "are for latent-state models."
            )
        if self.n_inputs_ and u is None:
            raise DataError(f"This model has {self.n_inputs_} input(s); pass u.")
        unknown = set(options) - {"hold", "method", "rtol", "atol", "bound", "max_nfev", "substeps"}
        if unknown:
            raise TypeError(f"Unknown simulation option(s) {sorted(unknown)}.")
        return self.system_.simulate(u, t=t, x0=x0, **options)

    # ------------------------------------------------------------------ system
    @property
    def system_(self) -> TaylorSystem:
        """The fitted dynamics as a `TaylorSystem` (built from the fitted coefficients).

        ``y = g(x, u)`` where an output equation was fitted, else ``y = x``.
        """
        check_is_fitted(self)
        return cached_system(self)

    # -------------------------------------------------------------- assessment
    def validate(
        self,
        x: Any,
        u: Any = None,
        t: Any = None,
        x_dot: Any = None,
        **simulate_kwargs: Any,
    ) -> ValidationReport:
        """One-step and free-run NRMSE, RMSE and fit % per state on a trajectory (`validate`).

        Several experiments (lists) give one row per state and experiment.
        """
        return validate_states(self, x, u, t, x_dot, **simulate_kwargs)


def _names(*specs: tuple[Sequence[str] | None, Any, Any, str]) -> tuple[list[str], ...]:
    """Names of states, inputs, outputs: given, else column names, else ``x1..``."""
    out = []
    for given, original, arr, stem in specs:
        k = 0 if arr is None else arr.shape[1]
        names = list(given) if given else (column_names(original) if original is not None else None)
        out.append(names or [f"{stem}{i + 1}" for i in range(k)])
    return tuple(out)


def _former_arguments(u: Any, args: tuple, t: Any, x0: Any) -> tuple[Any, Any, Any]:
    """``u``, ``t``, ``x0`` of a call in the former order ``simulate(x0, t, u)``, warned."""
    warnings.warn(
        "TaylorModel.simulate(x0, t, u) is deprecated: call simulate(u, t=t, x0=x0).",
        DeprecationWarning,
        stacklevel=3,
    )
    old = (u, *args)
    if len(old) > 3 or x0 is not None:
        raise TypeError("simulate(x0, t, u) takes at most three positional arguments.")
    return (old[2] if len(old) > 2 else None), (old[1] if len(old) > 1 else t), old[0]
