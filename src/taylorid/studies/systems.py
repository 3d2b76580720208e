"""Reference systems with known equations, for tests, the demo and the paper study.

- `FlexibleJointRobot`: the paper's single-link flexible-joint arm driven by a
  DC motor (eq. 12, with the current equation's sign fixed).
- `Duffing`: a polynomial oscillator whose exact coefficients lie in the
  basis, for recovery tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from ..basis._library import MonomialLibrary
from ..design import signals
from ..simulation._integrate import input_function

__all__ = [
    "Duffing",
    "Experiment",
    "FlexibleJointRobot",
    "RobotParameters",
    "SimulatedData",
    "paper_test",
]


@dataclass(frozen=True)
class RobotParameters:
    """Physical parameters of the flexible-joint robot (SI units, at the load shaft).

    The defaults describe a Quanser SRV02 rotary servo in high gear carrying
    the Quanser Rotary Flexible Joint module, with values from the Quanser
    SRV02 User Manual and Rotary Flexible Joint User Manual as transcribed
    here: motor armature resistance ``Rm = 2.6`` Ohm, inductance
    ``Lm = 0.18`` mH, torque and back-EMF constants ``kt = km = 7.68e-3``,
    gear ratio ``Kg = 70``, gearbox and motor efficiencies ``0.90`` and
    ``0.69``, equivalent inertia at the load ``Jeq = 2.08e-3`` kg m^2 and
    viscous friction ``Beq = 0.015`` N m s/rad; joint stiffness
    ``Ks = 1.61`` N m/rad, link inertia ``Jl = 5.9e-3`` kg m^2, link mass
    ``0.064`` kg with its centre of mass ``0.149`` m from the joint. Motor
    constants are referred to the load shaft: ``Km = eta_g eta_m Kg kt``,
    ``Kb = Kg km``. The module is normally mounted horizontally; the paper's
    model has a gravity term ``m g l sin(theta1)``, which corresponds to a
    link swinging in a vertical plane. The manuals could not be re-checked
    while writing this; confirm the numbers against your unit.

    ``back_emf_in_damping=True`` follows the paper (and the issue) in using
    ``K_MB = B + Km Kb / R`` as the motor's damping. With the current ``Ia``
    as a state, the back-EMF already enters through ``Ia``, so this counts
    the electrical damping twice; ``False`` uses ``K_MB = B`` (the physics).
    """

    I: float = 5.9e-3  # link inertia [kg m^2]  # noqa: E741
    m: float = 0.064  # link mass [kg]
    l: float = 0.149  # joint to centre of mass [m]  # noqa: E741
    g: float = 9.81  # gravity [m/s^2]
    fv: float = 4.0e-3  # link viscous friction [N m s/rad]
    K: float = 1.61  # joint stiffness [N m/rad]
    D: float = 1.0e-3  # joint damping [N m s/rad]
    J: float = 2.08e-3  # motor + gears inertia at the load [kg m^2]
    B: float = 0.015  # motor viscous friction at the load [N m s/rad]
    Km: float = 0.90 * 0.69 * 70 * 7.68e-3  # torque constant at the load [N m/A]
    Kb: float = 70 * 7.68e-3  # back-EMF constant at the load [V s/rad]
    R: float = 2.6  # armature resistance [Ohm]
    La: float = 0.18e-3  # armature inductance [H]
    back_emf_in_damping: bool = True

    @property
    def KMB(self) -> float:
        """Motor damping ``B + Km Kb / R`` (or ``B``, see ``back_emf_in_damping``)."""
        return self.B + (self.Km * self.Kb / self.R if self.back_emf_in_damping else 0.0)


@dataclass
class SimulatedData:
    """A simulated experiment: samples of time, states, true derivatives and input."""

    t: np.ndarray
    x: np.ndarray
    x_dot: np.ndarray
    u: np.ndarray
    x_noisy: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def x_measured(self) -> np.ndarray:
        """The noisy states where noise was requested, else the exact ones."""
        return self.x if self.x_noisy is None else self.x_noisy


def _simulate(
    system: Any,
    t: Any,
    u: Any,
    x0: Any,
    noise: float | None,
    seed: Any,
    hold: str,
    rtol: float,
    atol: float,
) -> SimulatedData:
    t = np.asarray(t, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64).reshape(len(t), -1)
    n = system.n_states
    x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=np.float64)

    u_at = input_function(t, u, hold)
    sol = solve_ivp(
        lambda tau, x: system.rhs(x[None, :], u_at(tau)[None, :])[0],
        (t[0], t[-1]),
        x0,
        method="LSODA",
        t_eval=t,
        rtol=rtol,
        atol=atol,
        jac=lambda tau, x: system.jacobian(x, u_at(tau)),
    )
    if not sol.success:
        raise RuntimeError(f"simulation of {type(system).__name__} failed: {sol.message}")
    x = sol.y.T
    x_dot = system.rhs(x, u)
    noisy = None
    if noise:
        rng = np.random.default_rng(seed)
        noisy = x + noise * np.std(x, axis=0) * rng.standard_normal(x.shape)
    info = {"method": "LSODA", "rtol": rtol, "atol": atol, "hold": hold, "noise": noise}
    return SimulatedData(t=t, x=x, x_dot=x_dot, u=u, x_noisy=noisy, info=info)


class FlexibleJointRobot:
    """Single-link flexible-joint robot arm driven by a DC motor (the paper's lab system).

    Equations (the paper's eq. 12 with the current equation's sign fixed)::

        I th1'' + m g l sin(th1) + fv th1' = Uc
        Uc = K (th2 - th1) + D (th2' - th1')
        J th2'' + K_MB th2' + Uc = Km Ia
        La Ia' = Vm - Kb th2' - R Ia

    States ``x = [th1, th1', th2, th2', Ia]`` (eq. 13: link angle and rate,
    motor angle and rate, armature current), input ``u = Vm`` [V].

    Parameters
    ----------
    params : RobotParameters, optional
        Any parameter set; defaults from a Quanser SRV02 + flexible joint rig.

    Examples
    --------
    >>> robot = FlexibleJointRobot()
    >>> robot.rhs(np.zeros((1, 5)), np.array([[1.0]]))[0, 4].round(1)
    np.float64(5555.6)
    """

    n_states = 5
    n_inputs = 1
    state_names = ("th1", "th1_dot", "th2", "th2_dot", "Ia")
    input_names = ("Vm",)

    def __init__(self, params: RobotParameters | None = None, **overrides: Any) -> None:
        p = params or RobotParameters()
        self.params = replace(p, **overrides) if overrides else p

    def rhs(self, x: Any, u: Any) -> np.ndarray:
        """``f(x, u)`` for arrays ``x`` (N, 5) and ``u`` (N, 1) or (N,): returns (N, 5)."""
        p = self.params
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        vm = np.asarray(u, dtype=np.float64).reshape(x.shape[0], -1)[:, 0]
        th1, w1, th2, w2, ia = x.T
        uc = p.K * (th2 - th1) + p.D * (w2 - w1)
        out = np.empty_like(x)
        out[:, 0] = w1
        out[:, 1] = (uc - p.m * p.g * p.l * np.sin(th1) - p.fv * w1) / p.I
        out[:, 2] = w2
        out[:, 3] = (p.Km * ia - p.KMB * w2 - uc) / p.J
        out[:, 4] = (vm - p.Kb * w2 - p.R * ia) / p.La
        return out

    def jacobian(self, x: Any, u: Any = None) -> np.ndarray:
        """``df/dx`` at one state (5,): a (5, 5) array."""
        p = self.params
        th1 = float(np.asarray(x).reshape(-1)[0])
        J = np.zeros((5, 5))
        J[0, 1] = 1.0
        J[1, 0] = (-p.K - p.m * p.g * p.l * math.cos(th1)) / p.I
        J[1, 1] = (-p.D - p.fv) / p.I
        J[1, 2] = p.K / p.I
        J[1, 3] = p.D / p.I
        J[2, 3] = 1.0
        J[3, 0] = p.K / p.J
        J[3, 1] = p.D / p.J
        J[3, 2] = -p.K / p.J
        J[3, 3] = (-p.KMB - p.D) / p.J
        J[3, 4] = p.Km / p.J
        J[4, 3] = -p.Kb / p.La
        J[4, 4] = -p.R / p.La
        return J

    def simulate(
        self,
        t: Any,
        u: Any,
        x0: Any = None,
        noise: float | None = None,
        seed: Any = None,
        *,
        hold: str = "cubic",
        rtol: float = 1e-8,
        atol: float = 1e-10,
    ) -> SimulatedData:
        """Integrate from ``x0`` (default rest) with `solve_ivp`.

        Method ``LSODA`` (it switches to BDF on the stiff electrical pole,
        ``-R/La`` = -14,400 rad/s with the defaults) with the analytic
        Jacobian, ``rtol=1e-8``, ``atol=1e-10``. The input runs between
        samples as a cubic spline through them (``hold="cubic"``, default),
        straight lines (``"linear"``) or held (``"zoh"``), see
        `taylorid.simulation.input_function`. Returns the sampled states, the true derivatives
        ``f(x, u)`` at the samples, the input and, with ``noise`` (relative
        size, e.g. 0.01 for 1 %), states with Gaussian noise of standard
        deviation ``noise * std(x_i)`` per state, seeded by ``seed``.
        """
        return _simulate(self, t, u, x0, noise, seed, hold, rtol, atol)

    def taylor_coefficients(self, degrees: Any = (1, 3), include_bias: bool = False) -> np.ndarray:
        """Exact Taylor coefficients of f about the origin in `MonomialLibrary` order.

        Returns an array (5, L) over ``z = [th1, th1', th2, th2', Ia, Vm]``; the
        only nonlinearity is ``sin(th1) = th1 - th1^3/6 + th1^5/120 - ...``.
        """
        p = self.params
        lib = MonomialLibrary(degrees, include_bias).build(6)
        P = lib.powers_
        coef = np.zeros((5, P.shape[0]))

        def col(exps: list[int]) -> int | None:
            hit = np.flatnonzero(np.all(P == np.array(exps), axis=1))
            return int(hit[0]) if hit.size else None

        def put(i: int, var: int, value: float, power: int = 1) -> None:
            e = [0] * 6
            e[var] = power
            c = col(e)
            if c is not None:
                coef[i, c] += value

        put(0, 1, 1.0)
        put(1, 0, -p.K / p.I)
        put(1, 1, -(p.D + p.fv) / p.I)
        put(1, 2, p.K / p.I)
        put(1, 3, p.D / p.I)
        for k in range(1, max(lib.degrees_) + 1, 2):
            put(1, 0, -p.m * p.g * p.l / p.I * (-1) ** ((k - 1) // 2) / math.factorial(k), k)
        put(2, 3, 1.0)
        put(3, 0, p.K / p.J)
        put(3, 1, p.D / p.J)
        put(3, 2, -p.K / p.J)
        put(3, 3, -(p.KMB + p.D) / p.J)
        put(3, 4, p.Km / p.J)
        put(4, 3, -p.Kb / p.La)
        put(4, 4, -p.R / p.La)
        put(4, 5, 1.0 / p.La)
        return coef


class Duffing:
    """Forced Duffing oscillator ``x1' = x2``, ``x2' = -k x1 - c x2 - a x1^3 + b u``.

    Polynomial, so its coefficients lie exactly in the basis ``(1, 3)``.
    """

    n_states = 2
    n_inputs = 1
    state_names = ("x1", "x2")
    input_names = ("u",)

    def __init__(self, k: float = 1.0, c: float = 0.2, a: float = 0.5, b: float = 1.0) -> None:
        self.k, self.c, self.a, self.b = k, c, a, b

    def rhs(self, x: Any, u: Any) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        uu = np.asarray(u, dtype=np.float64).reshape(x.shape[0], -1)[:, 0]
        return np.column_stack(
            [x[:, 1], -self.k * x[:, 0] - self.c * x[:, 1] - self.a * x[:, 0] ** 3 + self.b * uu]
        )

    def jacobian(self, x: Any, u: Any = None) -> np.ndarray:
        x1 = float(np.asarray(x).reshape(-1)[0])
        return np.array([[0.0, 1.0], [-self.k - 3 * self.a * x1**2, -self.c]])

    def simulate(
        self,
        t: Any,
        u: Any,
        x0: Any = None,
        noise: float | None = None,
        seed: Any = None,
        *,
        hold: str = "cubic",
        rtol: float = 1e-10,
        atol: float = 1e-12,
    ) -> SimulatedData:
        """As `FlexibleJointRobot.simulate`."""
        return _simulate(self, t, u, x0, noise, seed, hold, rtol, atol)

    def taylor_coefficients(self, degrees: Any = (1, 3), include_bias: bool = False) -> np.ndarray:
        """Exact coefficients (2, L) over ``z = [x1, x2, u]``."""
        lib = MonomialLibrary(degrees, include_bias).build(3)
        names = lib.get_feature_names(["x1", "x2", "u"])
        coef = np.zeros((2, len(names)))
        for i, term, v in [
            (0, "x2", 1.0),
            (1, "x1", -self.k),
            (1, "x2", -self.c),
            (1, "x1^3", -self.a),
            (1, "u", self.b),
        ]:
            if term in names:
                coef[i, names.index(term)] = v
        return coef


@dataclass
class Experiment:
    """An input record: times, input samples, a name."""

    t: np.ndarray
    u: np.ndarray
    name: str


def paper_test(
    k: int, *, duration: float = 10.0, dt: float = 1e-3, amplitude: float = 1.0, seed: int = 0
) -> Experiment:
    """The paper's three experiments as input records for the robot.

    1. a square wave (period 2 s): the paper's Test 1;
    2. a periodic signal with changes: a Schroeder-phase multisine, 0.2-8 Hz;
    3. random excitation: band-limited (8 Hz) Gaussian noise, seeded.

    All are limited to ``±amplitude`` volts and sampled every ``dt`` seconds.

    Examples
    --------
    >>> e = paper_test(2, duration=1.0)
    >>> e.name, e.t.shape, bool(np.max(np.abs(e.u)) <= 1.0 + 1e-12)
    ('test2-multisine', (1001,), True)
    """
    t = np.round(np.arange(0.0, duration + dt / 2, dt), 12)
    if k == 1:
        return Experiment(t, signals.square(t, period=2.0, amplitude=amplitude), "test1-square")
    if k == 2:
        u = signals.multisine(t, f_min=0.2, f_max=8.0, n_freqs=24, amplitude=amplitude)
        return Experiment(t, u, "test2-multisine")
    if k == 3:
        u = signals.band_limited_noise(t, bandwidth=8.0, amplitude=amplitude, seed=seed)
        return Experiment(t, u, "test3-noise")
    raise ValueError(f"The paper has tests 1, 2 and 3; got {k!r}.")
