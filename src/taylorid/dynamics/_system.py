"""`TaylorSystem`: the fitted dynamics, whichever estimator found them.

``x' = f(x, u)`` (or ``x[k+1] = f(x[k], u[k])``), ``y = g(x, u)``: a structure
(`StateSpaceStructure` or `LaggedStructure`) with its parameters, the names of
its inputs, outputs and states, its sampling, and the affine scalings between the
user's units and the model's coordinates. Both estimators produce one as
``system_`` and delegate to it; simulation, linearisation, the python-control
hand-off, equations and the system's own dictionary are written here once.

Units: ``u`` and ``y`` are always the user's; ``x`` is in the model's coordinates
(measured states as measured; latent states in the scaled coordinates the fit used).

A system is self-sufficient: it holds its `Scaling` and its initial-state estimator
(`WindowEstimator`), so it starts itself from measured samples; and it is its own
file: a system is read back from its `to_dict` when it is built, so what the model
file reader would refuse is refused here, before anything is written.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import DataError, ModelFileError
from ..simulation._linear import LinearStateSpace
from ..simulation._record import Simulation
from ..structures import Structure
from ..utils._optional import require
from ..utils._validation import as_2d, name_problem
from ._equations import render_equations
from ._initial import WindowEstimator
from ._run import free_run, operating_point, rest_state, simulate_measured
from ._scaling import Scaling
from ._systemdict import system_from_dict, system_to_dict

__all__ = ["Linearization", "TaylorSystem"]


@dataclass
class Linearization:
    """``(A, B, C, D)`` at an operating point; unpacks as the four matrices.

    ``x0`` (model coordinates) and ``u0`` (user units) are the operating point;
    ``time`` says whether ``A``, ``B`` are of ``x' = f`` (``"continuous"``) or of
    ``x[k+1] = f`` (``"discrete"``); ``dt`` is the sample time of a discrete system
    (``None`` where it was not recorded, and for continuous time).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x0: np.ndarray
    u0: np.ndarray
    dt: float | None
    time: str = ""

    def __post_init__(self) -> None:
        if not self.time:  # the former rule: a sample time means discrete time
            self.time = "continuous" if self.dt is None else "discrete"
        if self.time not in ("continuous", "discrete"):
            raise ValueError(f"time must be 'continuous' or 'discrete', got {self.time!r}.")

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
    scaling : Scaling, optional
        Model coordinates are ``(u - u_offset) / u_scale`` and
        ``(y - y_offset) / y_scale`` (default: the user's units). The four vectors may
        be given one by one instead (``u_offset=``, ...), as before `Scaling`.
    state_scale : ndarray, optional
        Largest ``|x_i|`` seen in training, for measured states: their simulation is
        guarded (stops at 10 times it) and continuous ones are integrated by
        `scipy.integrate.solve_ivp`. Without it (latent states) the system steps on
        its sample grid (RK4 with the input held, for continuous time).
    linear : LinearStateSpace, optional
        The linear model a latent fit started from (model coordinates).
    output_equation : bool
        Whether ``g`` was identified; without it ``y = x`` (measured states).

    Raises
    ------
    ModelFileError
        Where the system could not be saved and read back as it is (a non-finite
        coefficient, a name a file cannot hold): the field is named.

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
        scaling: Scaling | None = None,
        state_scale: np.ndarray | None = None,
        linear: LinearStateSpace | None = None,
        output_equation: bool = True,
        substeps: int = 1,
        **vectors: Any,
    ) -> None:
        if time not in ("continuous", "discrete"):
            raise ValueError(f"time must be 'continuous' or 'discrete', got {time!r}.")
        self.structure = structure
        self.theta = np.asarray(theta, dtype=float)
        self.input_names = list(input_names)  # checked by reading the system back, below
        self.output_names = list(output_names)
        self.state_names = list(state_names)
        self.time = time
        self.dt = None if dt is None else float(dt)
        self.scaling = scaling if scaling is not None else _scaling(structure, vectors)
        self.state_scale = None if state_scale is None else np.asarray(state_scale, float)
        self.linear = linear
        self.initial_state_estimator = WindowEstimator(linear)
        self.output_equation = bool(output_equation)
        self.substeps = int(substeps)
        self._check_reads_back()

    def _check_reads_back(self) -> None:
        """Read the system back from its own dictionary, as a model file would be read.

        What the reader refuses is refused here, naming the field, and what it reads
        is the same structure and parameters to the bit.
        """
        try:
            back = system_from_dict(self.to_dict(), "TaylorSystem")
        except ModelFileError as exc:
            raise ModelFileError(f"This system could not be saved and read back: {exc}") from None
        if not np.array_equal(back["theta"], self.theta) or back["structure"].kind != (
            self.structure.kind
        ):
            raise ModelFileError(
                f"This system could not be saved and read back: its {self.structure.kind} "
                f"structure does not rebuild its own parameters from its to_dict()."
            )

    # ------------------------------------------------------------ scaling (views)
    @property
    def u_offset(self) -> np.ndarray:
        return self.scaling.u_offset

    @property
    def u_scale(self) -> np.ndarray:
        return self.scaling.u_scale

    @property
    def y_offset(self) -> np.ndarray:
        return self.scaling.y_offset

    @property
    def y_scale(self) -> np.ndarray:
        return self.scaling.y_scale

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
        return self.scaling.scale_u(u)

    def scale_y(self, y: np.ndarray) -> np.ndarray:
        """User outputs to model coordinates."""
        return self.scaling.scale_y(y)

    def unscale_y(self, ys: np.ndarray) -> np.ndarray:
        """Model outputs to the user's units."""
        return self.scaling.unscale_y(ys)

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
        return rest_state(self, u0)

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
        u = np.zeros(m) if u0 is None else operating_point(u0, self.input_names, "u0")
        x = self.rest_state(u) if x0 is None else operating_point(x0, self.state_names, "x0")
        us = self.scale_u(u)[None]
        with np.errstate(over="ignore", invalid="ignore"):
            fx, fu, gx, gu = (a[0] for a in self.structure.jacobians(x[None], us, self.theta))
        ys = self.y_scale[:, None]
        mats = dict(
            A=fx, B=fu / self.u_scale[None, :], C=ys * gx, D=ys * gu / self.u_scale[None, :]
        )
        for key, value in mats.items():
            if not np.all(np.isfinite(value)):
                raise DataError(
                    f"The linearisation at x0 = {x.tolist()}, u0 = {u.tolist()} is not finite "
                    f"({key} overflows): the operating point is far beyond the model's range."
                )
        return Linearization(
            **mats,
            x0=x,
            u0=u,
            dt=None if self.time == "continuous" else self.dt,
            time=self.time,
        )

    def to_control(self, name: str = "taylorid") -> Any:
        """The system as a python-control ``NonlinearIOSystem`` (``pip install taylorid[control]``).

        Its signals carry this system's names; ``dt`` is 0 for continuous time.
        """
        why = name_problem(name)
        if why:
            raise DataError(f"to_control: the system's name {name!r:.40} {why}.")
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
    @property
    def min_init_window(self) -> int:
        """Fewest samples an init window needs: the state dimension, or the longest lag."""
        return int(self.structure.min_init_window())

    def initial_state(self, u: Any, y: Any, init_window: int) -> np.ndarray:
        """The state at sample 0 (model coordinates) that best explains the first
        ``init_window`` samples of ``u`` and ``y`` (user units), by the system's own
        initial-state estimator (`WindowEstimator`)."""
        m = self.n_inputs
        names = self.output_names
        U = (
            as_2d(u, "u", allow_1d=True, names=self.input_names)
            if m
            else np.zeros((len(as_2d(y, "y", True, names=names)), 0))
        )
        Y = as_2d(y, "y", allow_1d=True, names=names)
        if U.shape[1] != m or Y.shape[1] != self.n_outputs:
            raise DataError(
                f"Expected {m} input and {self.n_outputs} output column(s), got "
                f"{U.shape[1]} and {Y.shape[1]}."
            )
        w = _check_init_window(init_window, self.min_init_window, len(Y), self.n_states)
        return self.initial_state_estimator.estimate(
            self.structure, self.theta, self.scale_u(U), self.scale_y(Y), w
        )

    def simulate(
        self,
        u: Any = None,
        *args: Any,
        t: Any = None,
        x0: Any = None,
        y: Any = None,
        init_window: int | None = None,
        **options: Any,
    ) -> Simulation:
        """Free run driven by ``u`` (user units): one `Simulation` for every kind of system.

        Parameters
        ----------
        u : array (K, m), optional
            Inputs (None for an autonomous system, with ``t``).
        t : array (K,), optional
            Times; measured-state systems need them (their continuous ones are
            integrated over them), latent ones default to ``k dt``.
        x0 : array (n,), optional
            Initial state (model coordinates). Default: estimated from the first
            ``init_window`` samples of ``u`` and ``y`` where given (`initial_state`),
            else the origin of the model's coordinates (see `rest_state`).
        y : array (K, p), optional
            Measured outputs, for the init window.
        init_window : int, optional
            Samples that start the run. A lagged form's run starts after them, their
            outputs being the measured ones.
        **options
            Measured states only: ``hold``, ``method``, ``rtol``, ``atol``, ``bound``,
            ``max_nfev``, ``substeps`` (`taylorid.simulation.simulate_model`); they run
            guarded and stop at 10 times the training range with ``success=False``.

        The positional form ``simulate(u, x0)`` still works, with a `DeprecationWarning`.
        """
        if args:
            warnings.warn(
                "TaylorSystem.simulate(u, x0) is deprecated: pass x0=... by keyword.",
                DeprecationWarning,
                stacklevel=2,
            )
            if len(args) > 1 or x0 is not None:
                raise TypeError("simulate takes one positional argument, u.")
            x0 = args[0]
        if self.kind == "measured":
            return simulate_measured(self, u, x0, t, options)
        if options:
            raise TypeError(f"Unknown simulation option(s) {sorted(options)} for latent states.")
        m = self.n_inputs
        if u is None and m:
            raise DataError(f"This system has {m} input(s); pass u.")
        U = as_2d(u, "u", allow_1d=True, names=self.input_names) if m else np.zeros((_steps(t), 0))
        if U.shape[1] != m:
            raise DataError(f"Expected {m} input column(s), got {U.shape[1]}.")
        K, start, Y = len(U), 0, None
        if x0 is None and init_window is not None:
            if y is None:
                raise DataError("init_window needs the measured outputs y of that window.")
            Y = as_2d(y, "y", allow_1d=True, names=self.output_names)
            if len(Y) != K:
                raise DataError(f"u has {K} samples but y has {len(Y)}.")
            w = _check_init_window(init_window, self.min_init_window, K, self.n_states)
            x0 = self.initial_state(U, Y, w)
            start = self.structure.run_start(w)
        if t is not None and np.ndim(t) and len(t) != K:
            raise DataError(f"t has {len(t)} samples but u has {K}: give one time per input row.")
        sim = free_run(self, U[start:], x0)
        times = np.arange(K) * (self.dt or 1.0) if t is None else np.asarray(t, float)
        if start:  # before the first simulated sample: the measured outputs, the lag windows
            windows = self.structure.lag_states(self.scale_u(U[:start]), self.scale_y(Y[:start]))
            sim.x = np.vstack([windows, sim.x])
            sim.y = np.vstack([Y[:start], sim.y])
        sim.t, sim.u = times, U
        return sim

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
    def from_dict(cls, d: Any, where: str = "system", *, prefix: str = "system") -> TaylorSystem:
        """A system from `to_dict`'s output; a `ModelFileError` names the first bad field
        (``where`` is the file, ``prefix`` the system's place in it)."""
        return cls(**system_from_dict(d, where, prefix))

    # ----------------------------------------------------------------- copies
    @property
    def is_lagged(self) -> bool:
        """Whether the init window holds the state outright (a window of lagged outputs and
        inputs, the NARX form), so that a free run starts after it."""
        return self.structure.run_start(1) > 0


def _scaling(structure: Any, vectors: dict[str, Any]) -> Scaling:
    """A `Scaling` from the four vectors given one by one (each defaulting to no scaling)."""
    known = {"u_offset", "u_scale", "y_offset", "y_scale"}
    if set(vectors) - known:
        raise TypeError(f"Unknown argument(s) {sorted(set(vectors) - known)} for TaylorSystem.")
    m, p = structure.m, structure.p
    base = Scaling.identity(m, p)
    return Scaling(**{k: base.__dict__[k] if vectors.get(k) is None else vectors[k] for k in known})


def _check_init_window(w: Any, need: int, K: int, n: int) -> int:
    """``w`` if an init window of ``w`` samples serves ``n`` states on a ``K``-sample record."""
    if isinstance(w, bool) or not isinstance(w, int | np.integer):
        raise DataError(f"init_window must be a whole number of samples, got {w!r}.")
    w = int(w)
    if w < need or w > K:
        raise DataError(
            f"init_window={w} is too short for this model's {n} states: it needs at least "
            f"{need} samples (and at most the record's {K})."
            if w < need
            else f"init_window={w} is longer than the record ({K} samples)."
        )
    return w


def _steps(t: Any) -> int:
    if t is None:
        raise DataError("An autonomous system needs the times t (or their count) to simulate.")
    arr = np.asarray(t)
    return int(arr.shape[0]) if arr.ndim else int(arr)
