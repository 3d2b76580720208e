"""Loaders for public nonlinear system-identification benchmarks, from the user's own copy.

Each loader reads the benchmark's original files from a folder the caller
gives (nothing is downloaded, and no location is assumed) and returns the
estimation and test records as the benchmark's protocol defines them, with
the sampling time, units and the protocol's metric.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import DataError
from ..files._readers import Table, read_table
from ..files._safe import check_readable

__all__ = ["BENCHMARKS", "Benchmark", "Record", "load_benchmark", "periodic_response"]


@dataclass
class Record:
    """One experiment: input ``u`` (N, m) and output ``y`` (N,), sampled every ``ts``."""

    u: np.ndarray
    y: np.ndarray
    ts: float
    name: str

    @property
    def t(self) -> np.ndarray:
        return np.arange(len(self.y)) * self.ts


@dataclass
class Benchmark:
    """A benchmark's records and protocol."""

    name: str
    train: list[Record]
    tests: dict[str, Record]
    ts: float
    units: dict[str, str]
    init_window: int
    metric: str
    scale: float  # factor that turns an RMSE in the data's unit into the metric's unit
    published: dict[str, Any] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    #: Test sets that hold one period of a periodic steady state: a model is scored on its
    #: own steady state (`periodic_response`), not on its transient from rest.
    periodic: tuple[str, ...] = ()

    def score(self, y: np.ndarray, y_sim: np.ndarray) -> float:
        """The protocol's metric: ``scale * RMSE(y[w:], y_sim[w:])`` after the init window."""
        w = self.init_window
        k = min(len(y), len(y_sim))
        if k <= w or not np.all(np.isfinite(y_sim[w:k])):
            return float("inf")
        with np.errstate(over="ignore"):
            return float(self.scale * np.sqrt(np.mean((y[w:k] - y_sim[w:k]) ** 2)))


#: Periods a periodic test's input is repeated at most, and the change between the last two
#: periods' outputs (relative to their peak) below which the response is steady.
MAX_PERIODS, STEADY_RTOL = 64, 1e-9


def periodic_response(
    run: Any, u: np.ndarray, max_periods: int = MAX_PERIODS, rtol: float = STEADY_RTOL
) -> tuple[np.ndarray, int]:
    """A model's periodic steady state for one period of input ``u`` (K, m).

    ``run(U)`` simulates the inputs ``U`` from the protocol's start and returns the
    outputs; ``u`` is repeated 2, 4, ... times until the last two periods' outputs agree
    to ``rtol`` of their peak (or ``max_periods``); returns the last period's outputs and
    the periods run. A test record that is one steady-state period (Bouc-Wen's
    multisine) is so compared with the model's steady state, not with its transient.

    Examples
    --------
    >>> u = np.sin(2 * np.pi * np.arange(50) / 50)[:, None]
    >>> def run(U):  # y[k] = 0.5 y[k-1] + u[k], from rest
    ...     y, out = 0.0, []
    ...     for v in U[:, 0]:
    ...         y = 0.5 * y + v
    ...         out.append(y)
    ...     return np.array(out)
    >>> y, periods = periodic_response(run, u)
    >>> periods, bool(abs(y[0] - (0.5 * y[-1] + u[0, 0])) < 1e-12)
    (4, True)
    """
    K = len(u)
    periods = 2
    while True:
        y = np.asarray(run(np.tile(u, (periods, 1))))
        last, before = y[-K:], y[-2 * K : -K]
        if not np.all(np.isfinite(last)) or periods >= max_periods:  # diverged, or the cap
            return last, periods
        if np.max(np.abs(last - before)) <= rtol * np.max(np.abs(last)):
            return last, periods
        periods = min(2 * periods, max_periods)


def _need(folder: Path, *names: str) -> list[Path]:
    """The benchmark's files in ``folder``, each a regular, readable file (a FIFO is refused)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"benchmark folder not found: {folder}")
    paths = [folder / n for n in names]
    missing = [p.name for p in paths if not p.exists()]
    if missing:
        raise DataError(f"{folder} lacks the benchmark file(s): {', '.join(missing)}.")
    return [check_readable(p, "benchmark file") for p in paths]


def _vec(tab: Table, name: str) -> np.ndarray:
    """One named variable of a benchmark file as a float vector (its absence named)."""
    return tab.columns([name])[0][:, 0]


def _only(tab: Table) -> np.ndarray:
    """The one variable a single-variable benchmark file holds."""
    if tab.data.shape[1] != 1:
        raise DataError(
            f"{tab.path.name}: expected one variable, found {len(tab.names)}: {tab.names}."
        )
    return tab.data[:, 0]


def load_silverbox(folder: str | Path) -> Benchmark:
    """Silverbox (electronic Duffing oscillator), split as the ``nonlinear_benchmarks`` loader does.

    ``SNLS80mV.mat``: ``V1`` input, ``V2`` output [V], fs = 1e7/2^14 Hz. Test
    sets ``arrow_full = [100:40575]``, ``arrow_no_extrapolation`` (its first
    32,000), ``multisine`` (last 25 % of ``[40650:127400]``); estimation: the
    first 75 % of that block. Init window 50 samples; metric RMSE in mV.
    """
    (path,) = _need(Path(folder), "SNLS80mV.mat")
    tab = read_table(path)
    u, y = _vec(tab, "V1"), _vec(tab, "V2")
    ts = 2.0**14 / 1e7

    def rec(a: int, b: int, name: str) -> Record:
        return Record(u[a:b, None], y[a:b], ts, name)

    ms_a, ms_b = 40650, 127400
    split = ms_a + int(0.75 * (ms_b - ms_a))
    arrow = rec(100, 40575, "arrow_full")
    return Benchmark(
        name="silverbox",
        train=[rec(ms_a, split, "multisine_estimation")],
        tests={
            "multisine": rec(split, ms_b, "multisine"),
            "arrow_full": arrow,
            "arrow_no_extrapolation": Record(
                arrow.u[:32000], arrow.y[:32000], ts, "arrow_no_extrapolation"
            ),
        },
        ts=ts,
        units={"u": "V", "y": "V"},
        init_window=50,
        metric="RMSE [mV]",
        scale=1000.0,
        published={
            "PNLSS (Paduart et al. 2010)": {"arrow_full": 0.26},
            "SUBNET (Beintema et al. 2021)": {
                "multisine": 0.36,
                "arrow_full": 1.4,
                "arrow_no_extrapolation": 0.32,
            },
            "GP-NARX baseline (Champneys et al. 2024)": {
                "multisine": 0.301,
                "arrow_full": 0.60,
                "arrow_no_extrapolation": 0.259,
            },
            "polynomial NARX baseline (Champneys et al. 2024)": {
                "multisine": 0.640,
                "arrow_full": 2.25,
                "arrow_no_extrapolation": 0.571,
            },
            "linear state space (Champneys et al. 2024)": {
                "multisine": 6.96,
                "arrow_full": 14.4,
                "arrow_no_extrapolation": 6.58,
            },
        },
    )


#: EMPS motor constant [N/V] (force = gtau * vir), from the benchmark's description; the
#: data files do not hold it.
GTAU = 35.15065


def load_emps(folder: str | Path) -> Benchmark:
    """EMPS (prismatic axis with friction): estimate on DATA_EMPS, test on DATA_EMPS_PULSES.

    Input ``vir`` [V] (force = ``gtau * vir``), output ``qm`` [m], Ts = 1 ms.
    Init window 20 samples; metric RMSE in mm of the free-run simulation.
    """
    est, test = _need(Path(folder), "DATA_EMPS.mat", "DATA_EMPS_PULSES.mat")
    a, b = read_table(est), read_table(test)
    t = _vec(a, "t")
    if len(t) < 2:
        raise DataError(f"{est.name}: the variable 't' has fewer than 2 samples.")
    ts = float(t[1] - t[0])

    def rec(tab: Table, name: str) -> Record:
        return Record(_vec(tab, "vir")[:, None], _vec(tab, "qm"), ts, name)

    return Benchmark(
        name="emps",
        train=[rec(a, "estimation")],
        tests={"pulses": rec(b, "pulses")},
        ts=ts,
        units={"u": "V", "y": "m"},
        init_window=20,
        metric="RMSE [mm]",
        scale=1000.0,
        published={
            # its published test script loads DATA_EMPS.mat, the estimation record, for
            # "test" (forgi86/dynonet examples/EMPS/EMPS_test.py): not a pulses figure
            "dynoNet (Forgione & Piga 2021; on the estimation record)": {"pulses": 2.64},
            "CT SUBNET (Beintema et al. 2023)": {"pulses": 4.61},
            "polynomial NARX baseline (Champneys et al. 2024)": {"pulses": 5.17},
            "linear state space (Champneys et al. 2024)": {"pulses": 5.53},
        },
        info={"gtau": GTAU},
    )


def load_daisy_robot_arm(folder: str | Path) -> Benchmark:
    """DaISy 96-009 flexible robot arm: column 1 input (torque), column 2 output (acceleration).

    No sampling time is given (Ts = 1, normalised). Common practice: estimate on
    the first 512 samples, validate on the last 512. No ranked published score.
    """
    (path,) = _need(Path(folder), "robot_arm.dat")
    data = read_table(path).data
    if data.shape[1] < 2:
        raise DataError(f"{path.name}: expected two columns (input, output).")
    u, y = data[:, :1], data[:, 1]
    return Benchmark(
        name="daisy_robot_arm",
        train=[Record(u[:512], y[:512], 1.0, "first_512")],
        tests={"last_512": Record(u[512:], y[512:], 1.0, "last_512")},
        ts=1.0,
        units={"u": "(not given)", "y": "(not given)"},
        init_window=10,
        metric="RMSE [output units]",
        scale=1.0,
    )


def load_bouc_wen(folder: str | Path) -> Benchmark:
    """Bouc-Wen hysteretic oscillator (synthetic): train on ``train_multisine.csv``.

    Tests ``uval/yval_multisine.mat`` and ``uval/yval_sinesweep.mat``; fs = 750 Hz;
    input force [N], output displacement [m]; metric RMSE in m (simulation).
    """
    folder = Path(folder)
    tr, um, ym, us, ys = _need(
        folder,
        "train_multisine.csv",
        "uval_multisine.mat",
        "yval_multisine.mat",
        "uval_sinesweep.mat",
        "yval_sinesweep.mat",
    )
    tab = read_table(tr)
    uu, _ = tab.columns(["u_N"])
    yy = tab.columns(["y_m"])[0][:, 0]
    ts = 1.0 / 750.0

    def mat_vec(p: Path) -> np.ndarray:
        return _only(read_table(p))

    return Benchmark(
        name="bouc_wen",
        train=[Record(uu, yy, ts, "train_multisine")],
        tests={
            "multisine": Record(mat_vec(um)[:, None], mat_vec(ym), ts, "multisine"),
            "sinesweep": Record(mat_vec(us)[:, None], mat_vec(ys), ts, "sinesweep"),
        },
        ts=ts,
        units={"u": "N", "y": "m"},
        init_window=0,
        metric="RMSE [m]",
        scale=1.0,
        periodic=("multisine",),  # "one steady-state period of 8192 samples" (its document)
        published={
            "decoupled PNLSS (Esfahani et al. 2017)": {"multisine": 1.87e-5},
            "dynoNet (Forgione & Piga 2021)": {"multisine": 4.52e-5},
            "NFIR (Belz et al. 2017)": {"multisine": 16.3e-5},
        },
        info={"synthetic": True},
    )


def _first(tab: Table, name: str) -> float:
    """A constant a benchmark's CSV writes in its first row only (``Ts``, ``fs``)."""
    v = _vec(tab, name)
    if not (len(v) and np.isfinite(v[0]) and v[0] > 0):
        raise DataError(f"{tab.path.name}: the first row's {name!r} must be a positive number.")
    return float(v[0])


def load_cascaded_tanks(folder: str | Path) -> Benchmark:
    """Cascaded tanks (Schoukens, Mattsson, Wigren, Noël 2016): a pump's voltage in, the lower
    tank's level out [V], Ts = 4 s, 1,024 samples a record; the upper tank overflows.

    Estimate on ``uEst, yEst``, test on ``uVal, yVal`` (``dataBenchmark.csv``); the first
    4 test samples set the state (the ``nonlinear_benchmarks`` loader's window); metric
    RMSE in V of the free run.
    """
    (path,) = _need(Path(folder), "dataBenchmark.csv")
    tab = read_table(path)
    ts = _first(tab, "Ts")

    def rec(u: str, y: str, name: str) -> Record:
        return Record(_vec(tab, u)[:, None], _vec(tab, y), ts, name)

    return Benchmark(
        name="cascaded_tanks",
        train=[rec("uEst", "yEst", "estimation")],
        tests={"validation": rec("uVal", "yVal", "validation")},
        ts=ts,
        units={"u": "V", "y": "V"},
        init_window=4,
        metric="RMSE [V]",
        scale=1.0,
        published={
            "grey-box model with overflow (the best reported)": {"validation": 0.19},
            "NLSS2 (Relan et al. 2017)": {"validation": 0.34},
        },
    )


def load_wiener_hammerstein_2009(folder: str | Path) -> Benchmark:
    """Wiener-Hammerstein 2009 (Schoukens, Suykens, Ljung): an electronic circuit, a static
    diode nonlinearity between two third-order filters; fs = 51,200 Hz, voltages [V].

    The ``nonlinear_benchmarks`` loader's split (``WienerHammerBenchmark.csv``): samples
    5,200 to 183,999, the first 100,000 of them to estimate, the remaining 78,800 to
    test; the first 50 test samples set the state; metric RMSE in mV of the free run.
    """
    (path,) = _need(Path(folder), "WienerHammerBenchmark.csv")
    tab = read_table(path)
    ts = 1.0 / _first(tab, "fs")
    u, y = _vec(tab, "uBenchMark"), _vec(tab, "yBenchMark")
    if len(y) < 184_000:
        raise DataError(f"{path.name}: expected 188,000 samples, found {len(y)}.")
    a, cut, b = 5200, 5200 + 100_000, 184_000
    return Benchmark(
        name="wiener_hammerstein_2009",
        train=[Record(u[a:cut, None], y[a:cut], ts, "estimation")],
        tests={"test": Record(u[cut:b, None], y[cut:b], ts, "test")},
        ts=ts,
        units={"u": "V", "y": "V"},
        init_window=50,
        metric="RMSE [mV]",
        scale=1000.0,
        published={
            "SUBNET (Beintema, Toth, Schoukens 2021)": {"test": 0.241},
            "M. Schoukens, Pintelon, Rolain (2014)": {"test": 0.28},
            "GRU baseline (Champneys et al. 2024)": {"test": 3.97},
        },
    )


BENCHMARKS = {
    "silverbox": load_silverbox,
    "emps": load_emps,
    "daisy_robot_arm": load_daisy_robot_arm,
    "bouc_wen": load_bouc_wen,
    "cascaded_tanks": load_cascaded_tanks,
    "wiener_hammerstein_2009": load_wiener_hammerstein_2009,
}


def load_benchmark(name: str, folder: str | Path) -> Benchmark:
    """Load a benchmark by name from the folder that holds its files."""
    try:
        loader = BENCHMARKS[name]
    except KeyError:
        raise ValueError(
            f"Unknown benchmark {name!r}; choose one of {sorted(BENCHMARKS)}."
        ) from None
    return loader(folder)
