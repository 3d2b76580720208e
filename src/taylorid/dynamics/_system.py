"""`TaylorSystem`: the fitted dynamics, whichever estimator found them.

``x' = f(x, u)`` (or ``x[k+1] = f(x[k], u[k])``), ``y = g(x, u)``: a structure
(`StateSpaceStructure` or `LaggedStructure`) with its parameters, the names of
its inputs, outputs and states, its sampling, and the affine scalings between the
user's units and the model's coordinates. Both estimators produce one as
``system_`` and delegate to it; simulation, linearisation, the python-control
hand-off, equations and the system's own dictionary are written here once.

Units: ``u`` and ``y`` are always the user's; ``x`` is in the model's coordinates
(measured states as measured; latent states in the scaled coordinates the fit used).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import DataError
from ..utils._optional import require
from ._equations import render_equations
from ._linear import LinearStateSpace
from ._record import Simulation
from ._structures import LaggedStructure, Structure
from ._systemdict import system_from_dict, system_to_dict
from ._windows import simulate_windows
from .simulation import simulate_model

__all__ = ["Linearization", "TaylorSystem"]

#: Newton iterations for an equilibrium; the map is a polynomial, so a root nearby
#: converges quadratically in a handful, and 50 leaves room for a far start.
EQUILIBRIUM_ITERATIONS = 50


@dataclass
class Linearization:
    """``(A, B, C, D)`` at an operating point; unpacks as the four matrices.

    ``x0`` (model coordinates) and ``u0`` (user units) are the operating point; ``dt``
    is ``None`` for continuous time (``A``, ``B`` of ``x' = f``), the sample time for
    discrete time (of ``x[k+1] = f``).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x0: np.ndarray
    u0: np.ndarray
    dt: float | None

    def __iter__(self):
        return iter((self.A, self.B, self.C, self.D))

    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A``."""
        return np.linalg.eigvals(self.A)


class TaylorSystem:
    """Fitted dynamics ``x' = f(x, u)`` (or ``x[k+1] = f``), ``y = g(x, u)`` with Taylor f, g.

    Parameters
    ----------
    structure : Structure
        The parametrised equations (`StateSpaceStructure`, `LaggedStructure`).
    theta : ndarray
        Its parameters.
    input_names, output_names, state_names : sequence of str
        Names, for equations and python-control signals.
    time : {"continuous", "discrete"}
    dt : float or None
        Sample time (``None`` for a continuous system without one).
    u_offset, u_scale, y_offset, y_scale : ndarray, optional
        Model coordinates are ``(u - u_offset) / u_scale`` and
        ``(y - y_offset) / y_scale`` (default: the user's units).
    state_scale : ndarray, optional
        Largest ``|x_i|`` seen in training, for measured states: their simulation is
        guarded (stops at 10 times it) and continuous ones are integrated by
        `scipy.integrate.solve_ivp`. Without it (latent states) the system steps on
        its sample grid (RK4 with the input held, for continuous time).
    linear : LinearStateSpace, optional
        The linear model a latent fit started from (model coordinates).
    output_equation : bool
        Whether ``g`` was identified; without it ``y = x`` (measured states).

    Examples
    --------
    >>> import taylorid as ti
    >>> t = np.linspace(0, 10, 2001)
    >>> x = np.column_stack([np.sin(t), np.cos(t)])
    >>> system = ti.TaylorModel(degrees=(1,)).fit(x, t=t).system_
    >>> A, B, C, D = system.linearize()
    >>> A.round(3)
    array([[ 0.,  1.],
           [-1.,  0.]])
    >>> bool(system.simulate(t=t, x0=[0.0, 1.0]).success)
    True
    """

    def __init__(
        self,
        structure: Structure,
        theta: np.ndarray,
        *,
        input_names: Sequence[str],
        output_names: Sequence[str],
        state_names: Sequence[str],
        time: str,
        dt: float | None,
        u_offset: np.ndarray | None = None,
        u_scale: np.ndarray | None = None,
        y_offset: np.ndarray | None = None,
        y_scale: np.ndarray | None = None,
        state_scale: np.ndarray | None = None,
        linear: LinearStateSpace | None = None,
        output_equation: bool = True,
        substeps: int = 1,
    ) -> None:
        if time not in ("continuous", "discrete"):
            raise ValueError(f"time must be 'continuous' or 'discrete', got {time!r}.")
        self.structure = structure
        self.theta = np.asarray(theta, dtype=float)
        self.input_names = list(input_names)
        self.output_names = list(output_names)
        self.state_names = list(state_names)
        self.time = time
        self.dt = None if dt is None else float(dt)
        m, p = structure.m, structure.p
        self.u_offset = np.zeros(m) if u_offset is None else np.asarray(u_offset, float)
        self.u_scale = np.ones(m) if u_scale is None else np.asarray(u_scale, float)
        self.y_offset = np.zeros(p) if y_offset is None else np.asarray(y_offset, float)
        self.y_scale = np.ones(p) if y_scale is None else np.asarray(y_scale, float)
        self.state_scale = None if state_scale is None else np.asarray(state_scale, float)
        self.linear = linear
        self.output_equation = bool(output_equation)
        self.substeps = int(substeps)

    # ------------------------------------------------------------ dimensions
    @property
    def n_states(self) -> int:
        return int(self.structure.n)

    @property
    def n_inputs(self) -> int:
        return int(self.structure.m)

    @property
    def n_outputs(self) -> int:
        return int(self.structure.p)

    @property
    def n_params(self) -> int:
        """Free parameters of the structure."""
        return int(self.structure.n_params)

    @property
    def kind(self) -> str:
        """``"measured"`` (states measured, guarded simulation) or ``"latent"``."""
        return "latent" if self.state_scale is None else "measured"

    def __repr__(self) -> str:
        where = "continuous" if self.time == "continuous" else f"discrete, dt={self.dt:g}"
        return (
            f"TaylorSystem({type(self.structure).__name__}, {self.n_states} states, "
            f"{self.n_inputs} inputs, {self.n_outputs} outputs, {self.n_params} parameters, "
            f"{where})"
        )

    # ------------------------------------------------------------- coordinates
    def scale_u(self, u: np.ndarray) -> np.ndarray:
        """User inputs to model coordinates."""
        return (u - self.u_offset) / self.u_scale

    def scale_y(self, y: np.ndarray) -> np.ndarray:
        """User outputs to model coordinates."""
        return (y - self.y_offset) / self.y_scale

    def unscale_y(self, ys: np.ndarray) -> np.ndarray:
        """Model outputs to the user's units."""
        return ys * self.y_scale + self.y_offset

    def _batch(self, x: Any, u: Any) -> tuple[np.ndarray, np.ndarray, bool]:
        """States (B, n) and scaled inputs (B, m) from one point or rows; whether one point."""
        xa = np.asarray(x, dtype=np.float64)
        single = xa.ndim == 1
        X = np.atleast_2d(xa)
        n, m = self.n_states, self.n_inputs
        if X.shape[1] != n:
            raise DataError(f"Expected {n} state value(s) per row of x, got {X.shape[1]}.")
        if m and u is None:
            raise DataError(f"This system has {m} input(s); pass u.")
        U = np.zeros((len(X), 0)) if not m else np.asarray(u, dtype=np.float64).reshape(-1, m)
        if len(U) == 1 and len(X) > 1:
            U = np.repeat(U, len(X), axis=0)
        if len(U) != len(X):
            raise DataError(f"x has {len(X)} rows but u has {len(U)}.")
        return X, self.scale_u(U), single

    # --------------------------------------------------------------- equations
    def f(self, t: float, x: Any, u: Any = None, params: Any = None) -> np.ndarray:
        """``f(x, u)``: ``x'`` (continuous) or ``x[k+1]`` (discrete), python-control's signature.

        ``x`` is one state (n,) or rows (N, n); ``u`` in the user's units.
        """
        X, U, single = self._batch(x, u)
        out = self.structure.rate(X, U, self.theta)
        return out[0] if single else out

    def g(self, t: float, x: Any, u: Any = None, params: Any = None) -> np.ndarray:
        """``g(x, u)``: the outputs in the user's units, python-control's signature."""
        X, U, single = self._batch(x, u)
        out = self.unscale_y(self.structure.output(X, U, self.theta))
        return out[0] if single else out

    # --------------------------------------------------------------- analysis
    def rest_state(self, u0: Any = None) -> np.ndarray:
        """The equilibrium for the constant input ``u0`` (user units, default zero).

        Newton's method on ``f(x, u0) = x`` (discrete) or ``f(x, u0) = 0``
        (continuous) with the exact Jacobian, from the origin of the model's
        coordinates, each step halved until the residual falls (a saturating
        branch or a cubic makes full steps overshoot). Raises `DataError` if it
        does not converge.
        """
        m = self.n_inputs
        u = np.zeros(m) if u0 is None else np.asarray(u0, dtype=float).reshape(-1)
        if u.shape != (m,):
            raise DataError(f"Expected {m} input value(s) for the operating point, got {u.size}.")
        us = self.scale_u(u)[None]
        n = self.n_states
        x = np.zeros((1, n))
        eye = np.eye(n) if self.time == "discrete" else np.zeros((n, n))

        def residual(x: np.ndarray) -> np.ndarray:
            r = self.structure.rate(x, us, self.theta)[0]
            return r - x[0] if self.time == "discrete" else r

        r = residual(x)
        for _ in range(EQUILIBRIUM_ITERATIONS):
            if not np.all(np.isfinite(r)):
                break
            J = self.structure.jacobians(x, us, self.theta)[0][0] - eye
            step = np.linalg.lstsq(J, -r, rcond=None)[0]
            for _ in range(40):  # backtracking: the residual must fall
                r_new = residual(x + step[None])
                if np.all(np.isfinite(r_new)) and np.linalg.norm(r_new) < np.linalg.norm(r):
                    break
                step = step / 2
            else:  # no step lowers it: a root here, or none this way
                break
            x, r = x + step[None], r_new
            if np.linalg.norm(step) <= 1e-12 * (1.0 + np.linalg.norm(x)):
                return x[0]
        if np.all(np.isfinite(r)) and np.linalg.norm(r) <= 1e-10 * (1.0 + np.linalg.norm(x)):
            return x[0]
        raise DataError(
            f"No equilibrium found for the input {u.tolist()}: Newton's method did not "
            f"converge from the origin. Give the operating point x0 yourself."
        )

    def linearize(self, x0: Any = None, u0: Any = None) -> Linearization:
        """``(A, B, C, D)`` at an operating point, from the exact Jacobians of ``f`` and ``g``.

        Parameters
        ----------
        x0 : array (n,), optional
            State (model coordinates); default `rest_state` of ``u0``.
        u0 : array (m,), optional
            Input (user units); default zero.

        ``B`` and ``D`` are per user input unit, ``C`` and ``D`` in user output
        units. Continuous time gives the matrices of ``x' = f``, discrete time
        those of ``x[k+1] = f``.
        """
        m = self.n_inputs
        u = np.zeros(m) if u0 is None else np.asarray(u0, dtype=float).reshape(-1)
        if u.shape != (m,):
            raise DataError(f"Expected {m} input value(s) for the operating point, got {u.size}.")
        x = self.rest_state(u) if x0 is None else np.asarray(x0, dtype=float).reshape(-1)
        if x.shape != (self.n_states,):
            raise DataError(f"Expected {self.n_states} state value(s) in x0, got {x.size}.")
        us = self.scale_u(u)[None]
        fx, fu, gx, gu = (a[0] for a in self.structure.jacobians(x[None], us, self.theta))
        ys = self.y_scale[:, None]
        return Linearization(
            A=fx,
            B=fu / self.u_scale[None, :],
            C=ys * gx,
            D=ys * gu / self.u_scale[None, :],
            x0=x,
            u0=u,
            dt=None if self.time == "continuous" else self.dt,
        )

    def to_control(self, name: str = "taylorid") -> Any:
        """The system as a python-control ``NonlinearIOSystem`` (``pip install taylorid[control]``).

        Its signals carry this system's names; ``dt`` is 0 for continuous time.
        """
        control = require("control")
        return control.nlsys(
            self.f,
            self.g,
            inputs=self.input_names,
            outputs=self.output_names,
            states=self.state_names,
            dt=0 if self.time == "continuous" else (self.dt or True),
            name=name,
        )

    # -------------------------------------------------------------- simulation
    def simulate(
        self,
        u: Any = None,
        x0: Any = None,
        *,
        t: Any = None,
        **options: Any,
    ) -> Simulation:
        """Free run from ``x0`` driven by ``u`` (user units): one `Simulation` for every kind.

        Measured states (``kind == "measured"``) run guarded: they stop at 10 times
        the training range with ``success=False``; continuous ones are integrated
        over the times ``t`` by `taylorid.dynamics.simulate_model` (``options``:
        ``hold``, ``method``, ``rtol``, ``atol``, ``bound``, ``max_nfev``,
        ``substeps``). Latent states step on the sample grid from ``x0`` (default
        the origin of the model's coordinates); ``t`` defaults to ``k dt``.
        """
        n, m = self.n_states, self.n_inputs
        if self.kind == "measured":
            return self._simulate_measured(u, x0, t, options)
        if options:
            raise TypeError(f"Unknown simulation option(s) {sorted(options)} for latent states.")
        if u is None and m:
            raise DataError(f"This system has {m} input(s); pass u.")
        U = np.asarray(u, dtype=np.float64).reshape(-1, m) if m else np.zeros((_steps(t), 0))
        K = len(U)
        state = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).reshape(-1)
        if state.shape != (n,):
            raise DataError(f"x0 must have {n} entries, got shape {state.shape}.")
        ys, _, X = simulate_windows(
            self.structure, self.theta, state[None], self.scale_u(U)[None], states=True
        )
        y = self.unscale_y(ys[0])
        ok = bool(np.all(np.isfinite(y)))
        big = float(np.abs(X[0]).max()) if X[0].size else 0.0
        ok = ok and big < 1e12
        msg = (
            "The simulation reached the end of the time span."
            if ok
            else "The simulation diverged (states non-finite or beyond 1e12)."
        )
        times = np.arange(K) * (self.dt or 1.0) if t is None else np.asarray(t, float)
        return Simulation(times, X[0], y, U, ok, msg)

    def _simulate_measured(self, u: Any, x0: Any, t: Any, options: dict) -> Simulation:
        if t is None:
            raise DataError("A measured-state system needs the times t to simulate over.")
        if x0 is None:
            raise DataError("A measured-state system needs its initial state x0.")
        if self.n_inputs and u is None:
            raise DataError(f"This system has {self.n_inputs} input(s); pass u.")
        structure, theta, n = self.structure, self.theta, self.n_states
        F, _ = structure.split(theta)
        lib = structure.lib_f
        active = np.flatnonzero(structure.free_f.any(axis=0))
        Fa = F[:, active]

        def rhs(z: np.ndarray) -> np.ndarray:
            return Fa @ lib.transform_points(z[None, :])[0][active]

        def jac(z: np.ndarray) -> np.ndarray:
            return Fa @ lib.jacobian(z[None, :])[0][active][:, :n]

        res = simulate_model(
            rhs,
            jac,
            x0,
            t,
            u,
            discrete=self.time == "discrete",
            state_scale=self.state_scale,
            **options,
        )
        if self.output_equation and len(res.t):
            res.y = self.g(0.0, res.x, res.u if self.n_inputs else None)
        return res

    # --------------------------------------------------------------- printing
    def equations(
        self, format: str = "text", precision: int = 4, *, tol: float = 0.0, shown: Any = None
    ) -> str:
        """The equations as ``"text"``, ``"latex"`` or ``"python"`` (a module with ``f``, ``g``).

        Latent systems are written in their scaled coordinates (``u~``, ``y~``),
        with the scaling; the Python module takes and gives the user's units.
        ``tol`` hides text terms at or below it; ``shown(row, coef)`` may choose
        the coefficients of each equation.
        """
        return render_equations(self, format, precision, tol=tol, shown=shown)

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        """The system as plain JSON values (`from_dict` reads it back, every field checked)."""
        return system_to_dict(self)

    @classmethod
    def from_dict(cls, d: Any, where: str = "system") -> TaylorSystem:
        """A system from `to_dict`'s output; a `ModelFileError` names the first bad field."""
        return cls(**system_from_dict(d, where))

    # ----------------------------------------------------------------- copies
    @property
    def is_lagged(self) -> bool:
        """Whether the state is a window of lagged outputs and inputs (NARX form)."""
        return isinstance(self.structure, LaggedStructure)


def _steps(t: Any) -> int:
    if t is None:
        raise DataError("An autonomous system needs the times t (or their count) to simulate.")
    arr = np.asarray(t)
    return int(arr.shape[0]) if arr.ndim else int(arr)
