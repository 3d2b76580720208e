"""How measured trajectories become regression rows: one class per formulation.

- `DerivativeForm`: ``x'(t_k) = f(x_k, u_k)``, the paper's; ``x'`` measured or
  estimated by a derivative estimator.
- `IntegralForm`: the weak form, ``x(t_j + w) - x(t_j) = int f dt`` over
  windows of ``w`` samples, with no differentiation.
- `DiscreteForm`: ``x[k+1] = f(x[k], u[k])``.

Each gives the regression `Piece` s of a list of trajectories (what `fit`
solves, through `taylorid.sources`) and the one-step comparison of a fitted
model on one trajectory (what ``score``, ``validate`` and model selection
report). `formulation_for` picks the class from a model's ``time`` and
``formulation`` parameters: the only place those strings are read.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import DataError
from ..simulation._record import Record
from ..utils._validation import as_2d, check_time

__all__ = [
    "DerivativeForm",
    "DiscreteForm",
    "Formulation",
    "IntegralForm",
    "Piece",
    "formulation_for",
    "window_integrals",
]


@dataclass
class Piece:
    """Rows of one experiment that enter the regression.

    ``x`` and ``u`` are the states and inputs the basis is evaluated on (views
    of the data, never stacked whole), ``targets`` the left-hand sides, ``y``
    the outputs at the same rows; ``keep`` (optional) masks rows out (the ends
    a derivative estimator could not reach). For the integral form
    ``regressors`` holds the window integrals of the basis.
    """

    x: np.ndarray
    u: np.ndarray | None
    targets: np.ndarray
    y: np.ndarray | None = None
    keep: np.ndarray | None = None
    regressors: np.ndarray | None = None

    def z(self, a: int = 0, b: int | None = None) -> np.ndarray:
        """The basis variables ``[x, u]`` of rows ``a:b``."""
        xb = self.x[a:b]
        return xb if self.u is None else np.hstack([xb, self.u[a:b]])

    @property
    def length(self) -> int:
        """Rows of the piece before ``keep`` (of the regressors, for the integral form)."""
        return self.x.shape[0] if self.regressors is None else self.regressors.shape[0]

    @property
    def n_rows(self) -> int:
        """Rows that enter the regression."""
        if self.regressors is not None or self.keep is None:
            return self.length
        return int(self.keep.sum())


class Formulation:
    """Base class: ``pieces`` for fitting, ``one_step`` for assessment."""

    name = ""
    #: Whether the output equation shares the state equation's regressors (one solve).
    joint_output = True
    time = "continuous"

    def pieces(
        self, trajs: list[Record], differ: Any, smooth_states: bool, basis: Any
    ) -> tuple[list[Piece], int]:
        """The regression pieces of ``trajs`` and the number of samples trimmed."""
        raise NotImplementedError

    def one_step(
        self, model: Any, X: np.ndarray, U: np.ndarray | None, t: Any, x_dot: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Measured and predicted left-hand sides of a fitted ``model`` on one trajectory.

        Also the indices of the samples ``k`` they belong to (the rows of ``X``
        and ``U`` the basis was evaluated at): derivative estimators trim ends.
        """
        if x_dot is None:
            if t is None:
                raise DataError("Pass x_dot or t to compare the model's derivatives.")
            xd, valid = model.differentiation_(X, check_time(t, X.shape[0]))
        else:
            xd = as_2d(x_dot, "x_dot", allow_1d=X.shape[1] == 1)
            valid = np.ones(X.shape[0], dtype=bool)
        return xd[valid], model.predict(X, U)[valid], np.flatnonzero(valid)


class DerivativeForm(Formulation):
    """``x' = f(x, u)`` at every sample; ``x'`` measured or estimated."""

    name = "derivative"

    def pieces(
        self, trajs: list[Record], differ: Any, smooth_states: bool, basis: Any
    ) -> tuple[list[Piece], int]:
        out, trimmed = [], 0
        for k, tr in enumerate(trajs):
            where = f" (experiment {k})" if len(trajs) > 1 else ""
            xs = tr.x
            if tr.x_dot is not None:
                tgt, keep = tr.x_dot, None
            elif tr.t is not None:
                tgt, keep = differ(tr.x, tr.t)
                smoothed = getattr(differ, "x_smooth_", None)
                if smooth_states and smoothed is not None:
                    xs = smoothed  # the regressors get the same smoothing as the derivatives
                trimmed += int((~keep).sum())
                keep = None if keep.all() else keep
            else:
                raise DataError(
                    f"Pass x_dot (measured derivatives) or t (sample times or the sampling "
                    f"interval) so that derivatives can be estimated{where}."
                )
            out.append(Piece(xs, tr.u, tgt, tr.y, keep))
        return out, trimmed


class DiscreteForm(Formulation):
    """``x[k+1] = f(x[k], u[k])``: the basis at ``k`` against the state at ``k + 1``."""

    name = "discrete"
    time = "discrete"

    def pieces(
        self, trajs: list[Record], differ: Any, smooth_states: bool, basis: Any
    ) -> tuple[list[Piece], int]:
        out = []
        for tr in trajs:
            u = None if tr.u is None else tr.u[:-1]
            out.append(Piece(tr.x[:-1], u, tr.x[1:], None if tr.y is None else tr.y[:-1]))
        return out, 0

    def one_step(
        self, model: Any, X: np.ndarray, U: np.ndarray | None, t: Any, x_dot: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rows = np.arange(X.shape[0] - 1)
        return X[1:], model.predict(X[:-1], None if U is None else U[:-1]), rows


class IntegralForm(Formulation):
    """The weak form: increments over windows of ``window`` samples against basis integrals.

    The output equation, ``y = g(x, u)``, is fitted on the basis at the
    samples, so it is solved apart (``joint_output`` is False).
    """

    name = "integral"
    joint_output = False

    def __init__(self, window: int, quadrature: str) -> None:
        self.window = window
        self.quadrature = quadrature

    def pieces(
        self, trajs: list[Record], differ: Any, smooth_states: bool, basis: Any
    ) -> tuple[list[Piece], int]:
        out = []
        for k, tr in enumerate(trajs):
            if tr.t is None:
                where = f" (experiment {k})" if len(trajs) > 1 else ""
                raise DataError(f"The integral formulation needs t{where}.")
            theta = basis.transform(tr.z)
            reg, tgt = window_integrals(theta, tr.x, tr.t, self.window, self.quadrature)
            out.append(Piece(tr.x, tr.u, tgt, tr.y, None, reg))
        return out, 0


def window_integrals(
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


def formulation_for(time: str, formulation: str, window: int, quadrature: str) -> Formulation:
    """The formulation object for a model's ``time`` and ``formulation`` parameters."""
    if time not in ("continuous", "discrete"):
        raise ValueError(f"time must be 'continuous' or 'discrete', got {time!r}.")
    if formulation not in ("derivative", "integral"):
        raise ValueError(f"formulation must be 'derivative' or 'integral', got {formulation!r}.")
    if time == "discrete":
        if formulation == "integral":
            raise ValueError("The integral formulation is for continuous-time models.")
        return DiscreteForm()
    if formulation == "integral":
        return IntegralForm(window, quadrature)
    return DerivativeForm()
