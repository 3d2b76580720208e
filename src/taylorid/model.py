"""`TaylorModel`: the estimator that composes basis, derivatives, samples and solver.

``fit`` reads as the method: estimate derivatives (or take the given ones),
append the inputs to the states, evaluate the Taylor basis, solve for the
coefficients of every state equation (and of the output equation) at once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import metrics
from ._params import ParamsMixin
from ._validation import (
    as_2d,
    as_list,
    check_consistent_length,
    check_is_fitted,
    check_time,
    column_names,
    positive_int,
)
from .basis import MonomialLibrary
from .derivatives import Differentiator, get_differentiator
from .exceptions import DataError, ModelFileError
from .modelfile import read_document, write_document
from .simulation import SimulationResult, simulate_discrete, simulate_ode
from .solvers import LeastSquares, Solver, get_solver
from .statefile import state_parts, state_section

__all__ = ["TaylorModel", "ValidationReport"]


def _format_coef(c: float, precision: int) -> str:
    a = abs(c)
    if a == 0 or 1e-3 <= a < 1e5:
        return f"{a:.{precision}f}"
    return f"{a:.{precision}e}"


def _too_few(n_rows: int, L: int) -> DataError:
    return DataError(
        f"Too few samples: {n_rows} usable samples for L = {L} unknown coefficients per "
        f"equation. At least {L} are needed (more for least squares); use fewer degrees or "
        f"more data."
    )


def _abs_max(arrays: Sequence[np.ndarray], step: int = 1 << 16) -> np.ndarray:
    """Column-wise max |a| over several arrays, in row blocks (no full-size temporaries)."""
    out = np.zeros(arrays[0].shape[1])
    for a in arrays:
        for s in range(0, a.shape[0], step):
            np.maximum(out, np.max(np.abs(a[s : s + step]), axis=0), out=out)
    return out


def _is_dask(a: Any) -> bool:
    return type(a).__module__.split(".")[0] == "dask"


def _window_integrals(
    theta: np.ndarray, x: np.ndarray, t: np.ndarray, window: int, quadrature: str
) -> tuple[np.ndarray, np.ndarray]:
    """Regressors ``int_{t_j}^{t_j+w} theta dt`` and targets ``x(t_j+w) - x(t_j)``, all j."""
    w = int(window)
    if w < 1:
        raise ValueError(f"window must be at least 1 sample, got {window!r}.")
    if x.shape[0] <= w:
        raise DataError(f"The integral window ({w} samples) is longer than the experiment.")
    if quadrature == "trapezoid":
        from scipy.integrate import cumulative_trapezoid

        C = cumulative_trapezoid(theta, t, axis=0, initial=0.0)
    elif quadrature == "simpson":
        from scipy.integrate import cumulative_simpson

        C = cumulative_simpson(theta, x=t, axis=0, initial=0.0)
    else:
        raise ValueError(f"quadrature must be 'trapezoid' or 'simpson', got {quadrature!r}.")
    return C[w:] - C[:-w], x[w:] - x[:-w]


@dataclass
class _Trajectory:
    x: np.ndarray
    u: np.ndarray | None
    y: np.ndarray | None
    t: np.ndarray | None
    x_dot: np.ndarray | None


class TaylorModel(ParamsMixin):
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
        a `taylorid.derivatives` estimator or its name (``"fd"``, ``"savgol"``,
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
        if _is_dask(x):
            return self.fit_dask(
                x,
                u,
                x_dot=x_dot,
                t=t,
                y=y,
                state_names=state_names,
                input_names=input_names,
                output_names=output_names,
            )
        if self.time not in ("continuous", "discrete"):
            raise ValueError(f"time must be 'continuous' or 'discrete', got {self.time!r}.")
        diff_spec = self.differentiation if differentiation == "__default__" else differentiation
        trajs, names = self._collect(x, u, x_dot, t, y, state_names, input_names, output_names)
        self.state_names_, self.input_names_, self.output_names_ = names
        n = trajs[0].x.shape[1]
        m = 0 if trajs[0].u is None else trajs[0].u.shape[1]
        q = 0 if trajs[0].y is None else trajs[0].y.shape[1]
        self.n_states_, self.n_inputs_, self.n_outputs_ = n, m, q

        if self.formulation not in ("derivative", "integral"):
            raise ValueError(
                f"formulation must be 'derivative' or 'integral', got {self.formulation!r}."
            )
        if self.formulation == "integral" and self.time == "discrete":
            raise ValueError("The integral formulation is for continuous-time models.")
        library = MonomialLibrary(self.degrees, self.include_bias, self.extra_terms)
        library.build(n + m)
        all_names = library.get_feature_names(self.state_names_ + self.input_names_)
        support = self._support(library, all_names)
        L = int(support.sum())
        n_total = sum(tr.x.shape[0] for tr in trajs)
        if n_total < L:
            raise _too_few(n_total, L)
        self.library_, self.support_ = library, support
        differ = get_differentiator(diff_spec) if self.time == "continuous" else None
        solver = LeastSquares() if self.solver is None else get_solver(self.solver)
        if chunk_size is not None and isinstance(solver, LeastSquares):
            solver = type(solver)(
                **{
                    **solver.get_params(deep=False),
                    "chunk_size": positive_int(chunk_size, "chunk_size"),
                }
            )
        stream = isinstance(solver, LeastSquares) and self.formulation == "derivative"
        pieces, trimmed = [], 0  # (states, inputs, targets, outputs, rows kept)
        for k, tr in enumerate(trajs):
            where = f" (experiment {k})" if len(trajs) > 1 else ""
            xs, us = tr.x, tr.u
            if self.time == "discrete":
                keep = np.ones(tr.x.shape[0] - 1, dtype=bool)
                xs, us = tr.x[:-1], None if tr.u is None else tr.u[:-1]
                tgt, ys = tr.x[1:], None if tr.y is None else tr.y[:-1]
            elif self.formulation == "integral":
                if tr.t is None:
                    raise DataError(f"The integral formulation needs t{where}.")
                pieces.append((xs, us, None, tr.y, None, tr.t))
                continue
            else:
                if tr.x_dot is not None:
                    tgt, keep = tr.x_dot, np.ones(tr.x.shape[0], dtype=bool)
                elif tr.t is not None:
                    tgt, keep = differ(tr.x, tr.t)
                    smoothed = getattr(differ, "x_smooth_", None)
                    if self.smooth_states and smoothed is not None:
                        xs = smoothed  # the regressors get the same smoothing as the derivatives
                else:
                    raise DataError(
                        f"Pass x_dot (measured derivatives) or t (sample times or the sampling "
                        f"interval) so that derivatives can be estimated{where}."
                    )
                ys = tr.y
                trimmed += int((~keep).sum())
            pieces.append((xs, us, tgt, ys, None if keep.all() else keep, None))
        n_rows = sum(
            p[0].shape[0] - (0 if p[2] is not None else self.window)
            if p[4] is None
            else int(p[4].sum())
            for p in pieces
        )
        if n_rows < L:
            raise _too_few(n_rows, L)
        if stream:
            source = self._block_source(
                pieces, L, n + q, positive_int(solver.chunk_size, "LeastSquares.chunk_size")
            )
            coef = solver.solve_source(source, L)
            diag = dict(solver.diagnostics_)
            se = self._stderr(diag, diag.pop("_cov_unit", None))
            coef_x, coef_y = coef[:, :n], (coef[:, n:] if q else None)
            se_x, se_y = (None, None) if se is None else (se[:n], se[n:] if q else None)
            self.column_rms_ = np.asarray(diag["column_scale"])
            self.target_rms_ = np.asarray(diag.pop("_target_rms"))
        else:
            thetas, regs, tgts, outs = [], [], [], []
            for xs, us, tgt, ys, keep, tt in pieces:
                z = xs if us is None else np.hstack([xs, us])
                if keep is not None:
                    z = z[keep]
                theta = self._theta(z)
                if tt is not None:  # integral formulation
                    reg, tgt = _window_integrals(theta, xs, tt, self.window, self.quadrature)
                else:
                    reg, tgt = theta, tgt if keep is None else tgt[keep]
                    ys = ys if ys is None or keep is None else ys[keep]
                thetas.append(theta)
                regs.append(reg)
                tgts.append(tgt)
                if ys is not None:
                    outs.append(ys)
            R, T = np.vstack(regs), np.vstack(tgts)
            Theta_s = np.vstack(thetas)
            Y = np.vstack(outs) if q else None
            if q and self.formulation == "derivative":
                coef = solver.solve(R, np.hstack([T, Y]))
                diag = dict(solver.diagnostics_)
                se = self._stderr(diag, diag.pop("_cov_unit", None))
                coef_x, coef_y = coef[:, :n], coef[:, n:]
                se_x, se_y = (None, None) if se is None else (se[:n], se[n:])
            else:
                coef_x = solver.solve(R, T)
                diag = dict(solver.diagnostics_)
                se_x = self._stderr(diag, diag.pop("_cov_unit", None))
                coef_y, se_y = None, None
                if q:
                    out_solver = type(solver)(**solver.get_params(deep=False))
                    coef_y = out_solver.solve(Theta_s, Y)
                    odiag = dict(out_solver.diagnostics_)
                    se_y = self._stderr(odiag, odiag.pop("_cov_unit", None))
                    diag["output"] = odiag
            self.column_rms_ = np.sqrt(np.einsum("ij,ij->j", Theta_s, Theta_s) / Theta_s.shape[0])
            if self.formulation == "integral":
                fitted = Theta_s @ coef_x
                if coef_y is not None:
                    fitted = np.hstack([fitted, Theta_s @ coef_y])
            else:
                fitted = np.hstack([T, Y]) if q else T
            self.target_rms_ = np.sqrt(np.mean(fitted**2, axis=0))

        self._set_fitted(solver, differ, all_names, coef_x, coef_y, se_x, se_y, diag)
        diag.update(n_trajectories=len(trajs), n_samples_trimmed=trimmed)
        self.state_scale_ = _abs_max([tr.x for tr in trajs])
        return self

    def _set_fitted(
        self,
        solver: Solver,
        differ: Differentiator | None,
        all_names: list[str],
        coef_x: np.ndarray,
        coef_y: np.ndarray | None,
        se_x: np.ndarray | None,
        se_y: np.ndarray | None,
        diag: dict[str, Any],
    ) -> None:
        """The fitted attributes shared by `fit` and `fit_dask` (library_, support_ set)."""
        lib, support = self.library_, self.support_
        self.solver_ = solver
        self.differentiation_ = differ
        self.powers_ = lib.powers_[support[: lib.powers_.shape[0]]]
        self.feature_names_ = [nm for nm, keep in zip(all_names, support, strict=True) if keep]
        self.coef_ = np.ascontiguousarray(coef_x.T)
        self.coef_output_ = None if coef_y is None else np.ascontiguousarray(coef_y.T)
        self.coef_stderr_ = se_x
        self.coef_output_stderr_ = se_y
        diag.update(
            n_states=self.n_states_,
            n_inputs=self.n_inputs_,
            n_outputs=self.n_outputs_,
            formulation=self.formulation,
        )
        self.diagnostics_ = diag
        self.n_features_in_ = self.n_states_ + self.n_inputs_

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
        from ._optional import require

        da = require("dask.array")
        from .streaming import DaskSource

        def arr(a: Any) -> Any:
            if a is None:
                return None
            if hasattr(a, "to_dask_array"):
                a = a.to_dask_array(lengths=True)
            a = da.asarray(a).astype(np.float64)
            return a[:, None] if a.ndim == 1 else a

        names_from = column_names
        X, U, XD, Y = arr(x), arr(u), arr(x_dot), arr(y)
        if self.formulation != "derivative":
            raise ValueError("fit_dask supports formulation='derivative' only.")
        solver = LeastSquares() if self.solver is None else get_solver(self.solver)
        if not isinstance(solver, LeastSquares):
            raise ValueError("fit_dask supports the LeastSquares solver only.")
        n, m = X.shape[1], 0 if U is None else U.shape[1]
        q = 0 if Y is None else Y.shape[1]
        if self.time == "discrete":
            T = X[1:]
            X, U, Y = X[:-1], None if U is None else U[:-1], None if Y is None else Y[:-1]
        elif XD is not None:
            T = XD
        elif t is not None and np.ndim(t) == 0:
            T = da.gradient(X, float(t), axis=0)
        else:
            raise DataError(
                "Dask fits need x_dot, a scalar sampling interval t, or time='discrete'."
            )
        parts = [X] + ([U] if U is not None else []) + [T] + ([Y] if Y is not None else [])
        chunks = X.chunks[0]
        parts = [p.rechunk({0: chunks, 1: -1}) for p in parts]
        s_names = (
            list(state_names) if state_names else (names_from(x) or [f"x{i + 1}" for i in range(n)])
        )
        i_names = (
            list(input_names) if input_names else (names_from(u) or [f"u{i + 1}" for i in range(m)])
        )
        o_names = (
            list(output_names)
            if output_names
            else (names_from(y) or [f"y{i + 1}" for i in range(q)])
        )
        library = MonomialLibrary(self.degrees, self.include_bias, self.extra_terms).build(n + m)
        all_names = library.get_feature_names(s_names + i_names)
        support = self._support(library, all_names)
        self.library_, self.support_ = library, support
        L = int(support.sum())

        def build(*blocks: np.ndarray) -> np.ndarray:
            z = np.hstack(blocks[: 1 + (m > 0)])
            theta = library.transform(z)
            if not support.all():
                theta = theta[:, support]
            return np.hstack([theta, *blocks[1 + (m > 0) :]])

        import dask

        delayed_parts = [p.to_delayed().ravel() for p in parts]
        blocks = [dask.delayed(build)(*bs) for bs in zip(*delayed_parts, strict=True)]
        source = DaskSource(blocks, L + n + q)
        coef = solver.solve_source(source, L)
        diag = dict(solver.diagnostics_)
        se = self._stderr(diag, diag.pop("_cov_unit", None))
        self.state_names_, self.input_names_, self.output_names_ = s_names, i_names, o_names
        self.n_states_, self.n_inputs_, self.n_outputs_ = n, m, q
        self.column_rms_ = np.asarray(diag["column_scale"])
        self.target_rms_ = np.asarray(diag.pop("_target_rms"))
        self._set_fitted(
            solver,
            get_differentiator("fd") if self.time == "continuous" else None,
            all_names,
            coef[:, :n],
            coef[:, n:] if q else None,
            None if se is None else se[:n],
            None if se is None or not q else se[n:],
            diag,
        )
        diag.update(n_trajectories=1, n_samples_trimmed=0, n_blocks=len(blocks))
        self.state_scale_ = np.asarray(da.max(da.abs(X), axis=0).compute())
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
        from .streaming import SerialSource

        if not callable(chunks):
            raise ValueError("chunks must be a callable that returns an iterator of row blocks.")
        first = next(iter(chunks()), None)
        if first is None:
            raise DataError("chunks() produced no data.")
        x0 = np.asarray(first[0], dtype=float)
        u0 = None if first[1] is None else np.asarray(first[1], dtype=float).reshape(len(x0), -1)
        y0 = None if len(first) < 4 or first[3] is None else np.asarray(first[3], dtype=float)
        n, m = x0.shape[1], 0 if u0 is None else u0.shape[1]
        q = 0 if y0 is None else y0.reshape(len(x0), -1).shape[1]
        s_names = list(state_names or [f"x{i + 1}" for i in range(n)])
        i_names = list(input_names or [f"u{i + 1}" for i in range(m)])
        o_names = list(output_names or [f"y{i + 1}" for i in range(q)])
        self.state_names_, self.input_names_, self.output_names_ = s_names, i_names, o_names
        self.n_states_, self.n_inputs_, self.n_outputs_ = n, m, q
        library = MonomialLibrary(self.degrees, self.include_bias, self.extra_terms).build(n + m)
        all_names = library.get_feature_names(s_names + i_names)
        self.library_, self.support_ = library, self._support(library, all_names)
        L = int(self.support_.sum())
        solver = LeastSquares() if self.solver is None else get_solver(self.solver)
        if not isinstance(solver, LeastSquares):
            raise ValueError("fit_stream supports the LeastSquares solver only.")
        scale = np.zeros(n)

        def block(ch: Any) -> np.ndarray:
            xb = as_2d(ch[0], "x", names=s_names)
            ub = None if ch[1] is None else as_2d(ch[1], "u", allow_1d=True, names=i_names)
            xd = as_2d(ch[2], "x_dot", allow_1d=n == 1, names=s_names)
            cols = [xd]
            if q:
                cols.append(as_2d(ch[3], "y", allow_1d=True, names=o_names))
            check_consistent_length(x=xb, u=ub, x_dot=xd)
            np.maximum(scale, np.max(np.abs(xb), axis=0), out=scale)
            zb = xb if ub is None else np.hstack([xb, ub])
            return np.hstack([self._theta(zb), *cols])

        def factory() -> Any:
            for ch in chunks():
                yield lambda ch=ch: block(ch)

        coef = solver.solve_source(SerialSource(factory, L + n + q), L)
        diag = dict(solver.diagnostics_)
        se = self._stderr(diag, diag.pop("_cov_unit", None))
        self.column_rms_ = np.asarray(diag["column_scale"])
        self.target_rms_ = np.asarray(diag.pop("_target_rms"))
        self._set_fitted(
            solver,
            get_differentiator("fd"),
            all_names,
            coef[:, :n],
            coef[:, n:] if q else None,
            None if se is None else se[:n],
            None if se is None or not q else se[n:],
            diag,
        )
        diag.update(n_trajectories=1, n_samples_trimmed=0)
        self.state_scale_ = scale.copy()
        return self

    def _block_source(self, pieces: list[Any], L: int, n_targets: int, chunk: int) -> Any:
        """Row blocks ``[theta | targets]`` built on demand, never the whole basis at once."""
        from .streaming import SerialSource

        width = L + n_targets

        def make(xs: Any, us: Any, tgt: Any, ys: Any, keep: Any, a: int, b: int) -> np.ndarray:
            xb = xs[a:b]
            zb = xb if us is None else np.hstack([xb, us[a:b]])
            cols = [tgt[a:b]] + ([] if ys is None else [ys[a:b]])
            if keep is not None:
                kb = keep[a:b]
                zb, cols = zb[kb], [c[kb] for c in cols]
            M = np.empty((zb.shape[0], width))
            if self.support_.all():
                self.library_.transform(zb, out=M[:, :L])
            else:
                M[:, :L] = self._theta(zb)
            M[:, L:] = np.hstack(cols) if len(cols) > 1 else cols[0]
            return M

        def factory() -> Any:
            for xs, us, tgt, ys, keep, _ in pieces:
                for a in range(0, xs.shape[0], chunk):
                    yield lambda a=a, xs=xs, us=us, tgt=tgt, ys=ys, keep=keep: make(
                        xs, us, tgt, ys, keep, a, a + chunk
                    )

        return SerialSource(factory, width)

    def _support(self, library: MonomialLibrary, names: list[str]) -> np.ndarray:
        """Boolean mask of the basis columns kept by ``keep_terms`` / ``drop_terms``."""
        L = len(names)
        n_mono = library.powers_.shape[0]
        degree = np.concatenate([library.powers_.sum(axis=1), np.full(L - n_mono, -1)])

        def pick(spec: Any, what: str) -> np.ndarray:
            if isinstance(spec, str) and spec in ("odd", "even"):
                return (degree % 2 == (1 if spec == "odd" else 0)) & (degree >= 0)
            if isinstance(spec, str):
                spec = [spec]
            mask = np.zeros(L, dtype=bool)
            for term in spec:
                if term not in names:
                    raise ValueError(
                        f"{what} names a term {term!r} that is not in the basis; terms are "
                        f"named like {names[: min(4, L)]}."
                    )
                mask[names.index(term)] = True
            return mask

        support = np.ones(L, dtype=bool)
        if self.keep_terms is not None:
            support = pick(self.keep_terms, "keep_terms")
            support[degree < 0] |= self.keep_terms in ("odd", "even")  # extra terms stay
        if self.drop_terms is not None:
            support &= ~pick(self.drop_terms, "drop_terms")
        if not support.any():
            raise ValueError("keep_terms/drop_terms leave no basis term.")
        return support

    def _theta(self, z: np.ndarray) -> np.ndarray:
        theta = self.library_.transform(z)
        return theta if self.support_.all() else theta[:, self.support_]

    def _collect(
        self,
        x: Any,
        u: Any,
        x_dot: Any,
        t: Any,
        y: Any,
        state_names: Sequence[str] | None,
        input_names: Sequence[str] | None,
        output_names: Sequence[str] | None,
    ) -> tuple[list[_Trajectory], tuple[list[str], list[str], list[str]]]:
        xs = as_list(x)
        n_traj = len(xs)
        lists = {}
        for name, val in (("u", u), ("x_dot", x_dot), ("t", t), ("y", y)):
            if val is None:
                lists[name] = [None] * n_traj
            elif isinstance(x, list | tuple):
                if not isinstance(val, list | tuple) and name == "t" and np.ndim(val) == 0:
                    lists[name] = [val] * n_traj
                elif not isinstance(val, list | tuple) or len(val) != n_traj:
                    raise DataError(
                        f"x is a list of {n_traj} experiments, so {name} must be a list of "
                        f"{n_traj} as well."
                    )
                else:
                    lists[name] = list(val)
            else:
                lists[name] = [val]
        s_names = list(state_names) if state_names else column_names(xs[0])
        i_names = list(input_names) if input_names else column_names(lists["u"][0])
        o_names = list(output_names) if output_names else column_names(lists["y"][0])
        trajs = []
        n_cols = None
        for k in range(n_traj):
            X = as_2d(xs[k], "x", names=s_names)
            if n_cols is not None and X.shape[1] != n_cols:
                raise DataError(f"Experiment {k} has {X.shape[1]} states, expected {n_cols}.")
            n_cols = X.shape[1]
            U = (
                None
                if lists["u"][k] is None
                else as_2d(lists["u"][k], "u", allow_1d=True, names=i_names)
            )
            Y = (
                None
                if lists["y"][k] is None
                else as_2d(lists["y"][k], "y", allow_1d=True, names=o_names)
            )
            XD = None
            if lists["x_dot"][k] is not None:
                XD = as_2d(lists["x_dot"][k], "x_dot", allow_1d=X.shape[1] == 1, names=s_names)
                if XD.shape[1] != X.shape[1]:
                    raise DataError(f"x_dot has {XD.shape[1]} columns, x has {X.shape[1]}.")
            check_consistent_length(x=X, u=U, x_dot=XD, y=Y)
            T = None if lists["t"][k] is None else check_time(lists["t"][k], X.shape[0])
            trajs.append(_Trajectory(X, U, Y, T, XD))
        n = trajs[0].x.shape[1]
        m = 0 if trajs[0].u is None else trajs[0].u.shape[1]
        q = 0 if trajs[0].y is None else trajs[0].y.shape[1]
        for k, tr in enumerate(trajs):
            mk = 0 if tr.u is None else tr.u.shape[1]
            qk = 0 if tr.y is None else tr.y.shape[1]
            if (mk, qk) != (m, q):
                raise DataError(
                    f"Experiment {k} has {mk} inputs and {qk} outputs, expected {m} and {q}."
                )
        s_names = s_names or [f"x{i + 1}" for i in range(n)]
        i_names = i_names or [f"u{i + 1}" for i in range(m)]
        o_names = o_names or [f"y{i + 1}" for i in range(q)]
        for what, nm, cnt in (("state", s_names, n), ("input", i_names, m), ("output", o_names, q)):
            if len(nm) != cnt:
                raise DataError(f"Expected {cnt} {what} names, got {len(nm)}: {nm}.")
        all_names = s_names + i_names
        if len(set(all_names)) != len(all_names):
            raise DataError(f"State and input names must be distinct, got {all_names}.")
        return trajs, (s_names, i_names, o_names)

    @staticmethod
    def _stderr(diag: dict[str, Any], cov_unit: np.ndarray | None) -> np.ndarray | None:
        """Standard errors (n_targets, L) from a least-squares solve, or None."""
        if cov_unit is None:
            return None
        dof = diag["n_samples"] - diag["rank"]
        if dof <= 0:
            return None
        sigma2 = np.asarray(diag["residual_norm"]) ** 2 / dof
        se = np.sqrt(np.outer(sigma2, np.clip(np.diag(cov_unit), 0, None)))
        return se / np.asarray(diag["column_scale"])[None, :]

    # -------------------------------------------------------------- evaluation
    def _z(self, x: Any, u: Any) -> np.ndarray:
        check_is_fitted(self)
        X = as_2d(x, "x", names=self.state_names_)
        if X.shape[1] != self.n_states_:
            raise DataError(f"Expected {self.n_states_} states in x, got {X.shape[1]}.")
        if self.n_inputs_ == 0:
            if u is not None and np.size(u):
                raise DataError("This model was fitted without inputs, but u was given.")
            return X
        if u is None:
            raise DataError(f"This model has {self.n_inputs_} input(s); pass u.")
        U = as_2d(u, "u", allow_1d=True, names=self.input_names_)
        if U.shape[1] != self.n_inputs_:
            raise DataError(f"Expected {self.n_inputs_} inputs in u, got {U.shape[1]}.")
        check_consistent_length(x=X, u=U)
        return np.hstack([X, U])

    def predict(self, x: Any, u: Any = None) -> np.ndarray:
        """``f(x, u)`` at each sample: derivative estimates (N, n) (next states if discrete)."""
        return self._theta(self._z(x, u)) @ self.coef_.T

    def predict_output(self, x: Any, u: Any = None) -> np.ndarray:
        """``g(x, u)`` at each sample (N, q)."""
        check_is_fitted(self)
        if self.coef_output_ is None:
            raise DataError("This model has no output equation; fit it with y=... first.")
        return self._theta(self._z(x, u)) @ self.coef_output_.T

    def score(self, x: Any, u: Any = None, x_dot: Any = None, t: Any = None) -> float:
        """R^2 of ``predict`` against ``x_dot`` (or derivatives from ``t``), mean over states."""
        check_is_fitted(self)
        X = as_2d(x, "x")
        if self.time == "discrete":
            pred = self.predict(X[:-1], None if u is None else as_2d(u, "u", allow_1d=True)[:-1])
            return float(np.mean(metrics.r2(X[1:], pred)))
        if x_dot is None:
            if t is None:
                raise DataError("Pass x_dot or t to score the model.")
            x_dot, valid = self.differentiation_(X, check_time(t, X.shape[0]))
        else:
            x_dot = as_2d(x_dot, "x_dot", allow_1d=X.shape[1] == 1)
            valid = np.ones(X.shape[0], dtype=bool)
        pred = self.predict(X, u)
        return float(np.mean(metrics.r2(x_dot[valid], pred[valid])))

    # ------------------------------------------------------------- callables
    def _theta_points(self, z: np.ndarray) -> np.ndarray:
        """The kept basis columns at a few points z (B, p): cheap for small B."""
        theta = self.library_.transform_points(z)
        return theta if self.support_.all() else theta[:, self.support_]

    def _eval_one(self, z: np.ndarray) -> np.ndarray:
        return self._theta_points(z[None, :])[0]

    def _point(self, x: np.ndarray, u: Any) -> np.ndarray:
        """``[x, u]`` for one state vector, with both checked (no NaN from a missing input)."""
        if x.shape != (self.n_states_,):
            raise DataError(
                f"x must be one state vector of {self.n_states_} values, got {x.shape}."
            )
        if self.n_inputs_ == 0:
            if u is not None and np.size(u):
                raise DataError("This model was fitted without inputs, but u was given.")
            return x
        if u is None:
            raise DataError(f"This model has {self.n_inputs_} input(s); pass u.")
        u_arr = np.atleast_1d(np.asarray(u, dtype=np.float64))
        if u_arr.shape != (self.n_inputs_,):
            raise DataError(f"u must hold {self.n_inputs_} input value(s), got {u_arr.shape}.")
        return np.concatenate([x, u_arr])

    def _jac_one(self, z: np.ndarray) -> np.ndarray:
        dtheta = self.library_.jacobian(z[None, :])[0][self.support_]  # (L, p)
        return self.coef_ @ dtheta[:, : self.n_states_]

    def f(self, t: float, x: Any, u: Any = None, params: Any = None) -> np.ndarray:
        """State equation as a plain callable ``f(t, x, u)`` for `solve_ivp` or ``control.nlsys``.

        ``x`` is one state vector (n,) or an array (N, n).
        """
        check_is_fitted(self)
        x = np.asarray(x, dtype=np.float64)
        if x.ndim == 2:
            return self.predict(x, u)
        return self.coef_ @ self._eval_one(self._point(x, u))

    def g(self, t: float, x: Any, u: Any = None, params: Any = None) -> np.ndarray:
        """Output equation as a plain callable ``g(t, x, u)``."""
        check_is_fitted(self)
        if self.coef_output_ is None:
            raise DataError("This model has no output equation; fit it with y=... first.")
        x = np.asarray(x, dtype=np.float64)
        if x.ndim == 2:
            return self.predict_output(x, u)
        return self.coef_output_ @ self._eval_one(self._point(x, u))

    # ------------------------------------------------------------- simulation
    def simulate(
        self,
        x0: Any,
        t: Any,
        u: Any = None,
        *,
        hold: str = "cubic",
        method: str = "LSODA",
        rtol: float = 1e-6,
        atol: float | None = None,
        bound: Any = None,
        max_nfev: int | None = None,
        substeps: int = 1,
    ) -> SimulationResult:
        """Free-run simulation from ``x0`` over the times ``t`` driven by ``u``.

        Parameters
        ----------
        x0 : array (n,)
            Initial state.
        t : array (K,)
            Sample times (for a discrete model, only their count matters).
        u : array (K, m), callable ``u(t)``, or None
            Input samples or function.
        hold : {"cubic", "linear", "zoh"}
            Input between samples: a cubic spline through the samples
            (default; smooth, so stiff models integrate quickly), straight
            lines, or held (zero-order hold).
        method : str
            ``solve_ivp`` method (default ``"LSODA"``, which handles stiff
            models), or ``"rk4"`` (fixed step, ``substeps`` per sample).
        rtol, atol : float
            Tolerances; ``atol`` defaults to ``1e-9`` times the training state scale.
        bound : float or array (n,), optional
            Stop when ``|x_i|`` exceeds it; default 10 times the largest
            ``|x_i|`` seen in training.
        max_nfev : int, optional
            Evaluation budget (default ``2000 * len(t)``).

        Returns
        -------
        SimulationResult
            ``t``, ``x``, ``y`` (if an output equation was fitted), ``success``, ``message``.
        """
        check_is_fitted(self)
        n = self.n_states_
        x0 = np.asarray(x0, dtype=np.float64).reshape(-1)
        if x0.shape[0] != n:
            raise DataError(f"Expected {n} initial states in x0, got {x0.shape[0]}.")
        t_arr = np.asarray(t, dtype=np.float64)
        K = int(t_arr.shape[0]) if t_arr.ndim else int(t_arr)
        if self.n_inputs_ and u is None:
            raise DataError(f"This model has {self.n_inputs_} input(s); pass u.")
        scale = np.where(self.state_scale_ > 0, self.state_scale_, 1.0)
        bound = 10.0 * scale if bound is None else bound
        u_arr = None
        if u is not None and not callable(u):
            u_arr = as_2d(u, "u", allow_1d=True)
            if u_arr.shape[0] != K:
                raise DataError(
                    "Found input variables with inconsistent numbers of samples: "
                    f"[t: {K}, u: {u_arr.shape[0]}]."
                )
        if self.time == "discrete":
            step = lambda xk, uk: self.coef_ @ self._eval_one(np.concatenate([xk, uk]))  # noqa: E731
            res = simulate_discrete(
                step, x0, K, u_arr, bound=bound, t=t_arr if t_arr.ndim else None
            )
        else:
            t_arr = check_time(t_arr, K)
            rhs = lambda xk, uk: self.coef_ @ self._eval_one(np.concatenate([xk, uk]))  # noqa: E731
            jac = lambda xk, uk: self._jac_one(np.concatenate([xk, uk]))  # noqa: E731
            res = simulate_ode(
                rhs,
                x0,
                t_arr,
                u if callable(u) else u_arr,
                hold=hold,
                method=method,
                rtol=rtol,
                atol=1e-9 * scale if atol is None else atol,
                bound=bound,
                max_nfev=max_nfev,
                jac=jac,
                substeps=substeps,
            )
        if self.coef_output_ is not None and len(res.t):
            res.y = self.predict_output(res.x, res.u if self.n_inputs_ else None)
        return res

    # -------------------------------------------------------------- validation
    def validate(
        self,
        x: Any,
        u: Any = None,
        t: Any = None,
        x_dot: Any = None,
        **simulate_kwargs: Any,
    ) -> ValidationReport:
        """One-step (derivative) and free-run figures per state on a validation trajectory.

        NRMSE is normalised by the standard deviation of the measured signal.
        Several experiments (lists) give one row per state and experiment,
        each simulated from its own initial state.
        """
        check_is_fitted(self)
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
                self.validate(x[k], nth(u, k), nth(t, k), nth(x_dot, k), **simulate_kwargs)
                for k in range(n_exp)
            ]
            rows = [dict(r, experiment=k) for k, rep in enumerate(reports) for r in rep.rows]
            return ValidationReport(
                rows=rows,
                simulation=reports[0].simulation,
                n_samples=sum(r.n_samples for r in reports),
                simulations=[r.simulation for r in reports],
            )
        X = as_2d(x, "x", names=self.state_names_)
        if t is None:
            raise DataError("validate needs t (sample times or the sampling interval).")
        tt = (
            check_time(t, X.shape[0])
            if self.time == "continuous"
            else np.arange(X.shape[0], dtype=float)
        )
        U = None if u is None else as_2d(u, "u", allow_1d=True)
        if self.time == "continuous":
            if x_dot is None:
                xd, valid = self.differentiation_(X, tt)
            else:
                xd, valid = as_2d(x_dot, "x_dot"), np.ones(X.shape[0], dtype=bool)
            pred = self.predict(X, U)
            one = metrics.nrmse(xd[valid], pred[valid])
        else:
            pred = self.predict(X[:-1], None if U is None else U[:-1])
            one = metrics.nrmse(X[1:], pred)
        sim = self.simulate(X[0], tt, U, **simulate_kwargs)
        k = len(sim.t)
        rows = []
        for i, name in enumerate(self.state_names_):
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

    # ------------------------------------------------------------------ output
    def equations(
        self,
        precision: int = 4,
        *,
        uncertainty: bool = False,
        tol: float = 0.0,
        min_contribution: float = 0.0,
    ) -> str:
        """One readable line per state (and output), e.g. ``x1' = 1.0000 x2``.

        Parameters
        ----------
        precision : int
            Digits after the decimal point.
        uncertainty : bool
            Show ``± standard error`` after each coefficient (least squares only).
        tol : float
            Hide terms whose coefficient has absolute value <= ``tol``.
        min_contribution : float
            Hide terms whose RMS contribution over the fitted data,
            ``|c_j| rms(theta_j)``, is below this fraction of the RMS of the
            equation's left-hand side (e.g. ``1e-3``: terms under 0.1 %).
        """
        check_is_fitted(self)
        lines = []
        lhs_state = (lambda s: f"{s}[k+1]") if self.time == "discrete" else (lambda s: f"{s}'")
        n = self.n_states_
        blocks = [(self.coef_, self.coef_stderr_, [lhs_state(s) for s in self.state_names_], 0)]
        if self.coef_output_ is not None:
            blocks.append(
                (self.coef_output_, self.coef_output_stderr_, list(self.output_names_), n)
            )
        if uncertainty and self.coef_stderr_ is None:
            raise DataError(
                "Standard errors need a least-squares fit with more samples than coefficients."
            )
        for coef, se, lhs, offset in blocks:
            for i, name in enumerate(lhs):
                terms = []
                floor = min_contribution * self.target_rms_[offset + i]
                for j, c in enumerate(coef[i]):
                    if c == 0 or abs(c) <= tol or abs(c) * self.column_rms_[j] < floor:
                        continue
                    sign = "-" if c < 0 else "+"
                    body = _format_coef(c, precision)
                    if uncertainty:
                        body = f"({body} ± {_format_coef(se[i, j], precision)})"
                    feat = self.feature_names_[j]
                    term = body if feat == "1" else f"{body} {feat}"
                    terms.append((sign, term))
                if not terms:
                    rhs = "0"
                else:
                    first_sign, first = terms[0]
                    rhs = ("-" if first_sign == "-" else "") + first
                    rhs += "".join(f" {s} {tm}" for s, tm in terms[1:])
                lines.append(f"{name} = {rhs}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """The fitted model as plain JSON values: a model file's ``model`` section."""
        check_is_fitted(self)
        return state_section(self)

    @classmethod
    def from_dict(cls, section: Any, where: str = "model") -> TaylorModel:
        """A fitted model from a ``model`` section, checked field by field (`to_dict`'s inverse).

        Raises `ModelFileError` naming the first bad field; nothing is evaluated.
        """
        parts = state_parts(section, where)
        model = cls(**parts["params"])
        names = parts["names"]
        model.library_, model.support_ = parts["library"], parts["support"]
        model.state_names_, model.input_names_, model.output_names_ = names
        model.n_states_, model.n_inputs_, model.n_outputs_ = (len(v) for v in names)
        model.n_features_in_ = model.n_states_ + model.n_inputs_
        model.powers_, model.feature_names_ = parts["powers"], parts["feature_names"]
        model.coef_, model.coef_output_ = parts["coef"], parts["coef_output"]
        model.coef_stderr_ = parts["coef_stderr"]
        model.coef_output_stderr_ = parts["coef_output_stderr"]
        model.column_rms_, model.target_rms_ = parts["column_rms"], parts["target_rms"]
        model.state_scale_ = parts["state_scale"]
        try:
            model.differentiation_ = get_differentiator(parts["differentiation"])
        except ValueError:
            raise ModelFileError(
                f"{where}: field 'model.differentiation' names no known estimator: "
                f"{str(parts['differentiation'])[:40]!r}."
            ) from None
        model.solver_ = None
        model.diagnostics_, model.provenance_ = {}, {}
        return model

    def save(
        self, path: Any, *, provenance: dict[str, Any] | None = None, inputs: Sequence[Any] = ()
    ) -> None:
        """Write the fitted model to a versioned JSON file, atomically (`taylorid.files`).

        ``inputs`` are files the path must not be (the data the model came from).
        """
        write_document(path, "state", self.to_dict(), self.diagnostics_, provenance, inputs=inputs)

    @classmethod
    def load(cls, path: Any) -> TaylorModel:
        """Read a model file of kind ``"state"``; it is validated, and nothing in it is executed."""
        kind, section, doc = read_document(path)
        name = Path(path).name
        if kind != "state":
            raise ModelFileError(f"{name} holds an input-output model; use TaylorIOModel.load.")
        model = cls.from_dict(section, name)
        model.diagnostics_, model.provenance_ = doc["diagnostics"], doc["provenance"]
        return model

    def coefficient_table(self) -> list[dict[str, Any]]:
        """Rows ``{equation, term, coef, stderr, ci95_low, ci95_high}`` of every coefficient."""
        check_is_fitted(self)
        rows = []
        blocks = [(self.coef_, self.coef_stderr_, [f"{s}'" for s in self.state_names_])]
        if self.coef_output_ is not None:
            blocks.append((self.coef_output_, self.coef_output_stderr_, list(self.output_names_)))
        for coef, se, lhs in blocks:
            for i, name in enumerate(lhs):
                for j, feat in enumerate(self.feature_names_):
                    s = float(se[i, j]) if se is not None else math.nan
                    rows.append(
                        {
                            "equation": name,
                            "term": feat,
                            "coef": float(coef[i, j]),
                            "stderr": s,
                            "ci95_low": float(coef[i, j] - 1.96 * s),
                            "ci95_high": float(coef[i, j] + 1.96 * s),
                        }
                    )
        return rows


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
