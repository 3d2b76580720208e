"""`Settings`: a `TaylorIOModel`'s parameters, checked once, as the fitting stages read them.

`check_settings` validates every parameter of the estimator (types, ranges, the
spelling of ``degrees``) and returns a frozen `Settings`; `Settings.bound_to` adds
what the data fix (inputs, outputs, sample time). The initialisation and the
stages take a `Settings` and return values: they never see or write the
estimator. `FitPlan` is what the initialisation hands the stages.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import DataError
from ..simulation._windows import Windows
from ..structures import check_branch_kinds

__all__ = ["OVERRULE", "FitPlan", "Settings", "check_settings"]

#: With ``n_states="auto"``, the order the subspace models choose and the next one are each
#: refined by simulation error, as linear models and (where the data hold enough samples
#: for its terms) as Taylor models, and judged as a user runs them; the next order wins
#: only if its best candidate halves the held-out error of the chosen order's best. A
#: strongly nonlinear plant (stick-slip friction) can make every subspace model so poor
#: that one state looks as good as two (refined: ten times worse); a hysteresis is a state
#: no linear model shows (`_refined_order`); a smooth plant's best linear approximation
#: gains a few per cent per extra state (Silverbox: 8 % from 2 to 4) that its Taylor
#: model does not need.
#: A hysteresis state is one more state too: it is kept only if it halves the held-out
#: error of the candidate it extends (`taylorid.latent._select`).
OVERRULE = 0.5
#: The largest Taylor degree an input-output model takes: beyond it the basis of even a
#: few states explodes and the polynomial extrapolates wildly.
MAX_IO_DEGREE = 9


@dataclass(frozen=True)
class Settings:
    """The checked parameters of one `TaylorIOModel` fit (see its docstring for each)."""

    n_states: int | str
    taylor_degrees: tuple[int, ...]  # the nonlinear degrees: ``degrees`` less 1
    structure: str
    lags: tuple[int, int]
    feedthrough: bool
    nonlinear_output: bool
    term_selection: str | None
    include_bias: bool
    time: str
    substeps: int
    block_rows: int | None
    window: int | None
    max_iter: int
    patience: int
    validation_fraction: float
    max_order: int | str
    stress_factor: float | None
    extra_terms: tuple[Any, ...] = ()
    branches: tuple[str, ...] | str = ()  # "auto": tanh ones, as many as the directions
    hysteresis: bool = False  # a candidate with a Bouc-Wen hysteresis state (state form)
    prune: bool = True  # the winner's negligible terms removed (`taylorid.latent._prune`)
    time_budget: float | None = None  # seconds for what the fit can skip (`_budget`)
    internal_start: bool = False  # the linear part from an even output's internal signal
    n_inputs: int = 0
    n_outputs: int = 0
    dt: float = 1.0
    client: Any = None  # a dask.distributed client the windows' sums run on (`WindowSums`)

    @property
    def degrees(self) -> tuple[int, ...]:
        """All degrees of ``f``, the linear part included: ``(1, *taylor_degrees)``."""
        return (1, *self.taylor_degrees)

    def bound_to(self, n_inputs: int, n_outputs: int, dt: float, client: Any = None) -> Settings:
        """These settings with the dimensions and sample time of the data, and the Dask
        client its windows run on (None: this process)."""
        return dataclasses.replace(
            self, n_inputs=n_inputs, n_outputs=n_outputs, dt=float(dt), client=client
        )


@dataclass
class FitPlan:
    """The windows a fit minimises over: stage lengths, estimation and held-out windows.

    ``stages`` are ``(window length, burn-in)`` pairs, short then long; ``records``
    the estimation records ``(u, y, states)`` cut into windows per stage; ``held``
    the held-out windows from their smoothed states (each round of the stages
    re-estimates them, and puts the originals back when done, so that every
    candidate is judged from the same start); ``bound`` the state clip of every
    simulation; ``initial_state`` the estimate of a record's state from its first
    samples, as a user's record gets it (state form).
    """

    stages: list[tuple[int, int]]
    records: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
    held: Windows
    bound: float
    initial_state: Any = None  # (form, theta, U, Y, w) -> x0 from a record's first samples
    branch_directions: Any = None  # (n + m or nz, r): where the branches start
    refined: dict[str, Any] = dataclasses.field(default_factory=dict)  # name: (form, theta, diag)
    fallbacks: dict[str, Any] = dataclasses.field(default_factory=dict)  # name: (form, start)
    score: Any = None  # (form, theta) -> held-out MSE as a user runs the model


def _is_int(v: Any) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool)


def _degrees(degs: Any) -> tuple[int, ...]:
    """The nonlinear degrees from ``degrees``, which lists the linear part (1) too.

    The old spelling without 1 (``(2, 3)``, or ``()`` for the linear model) is
    read as if 1 were there, with a `FutureWarning`, for this version.
    """
    if isinstance(degs, str | bytes) or not isinstance(degs, Sequence):
        raise DataError(f"degrees must be a sequence of integers, got {degs!r}.")
    for d in degs:
        if not _is_int(d) or d < 1 or d > MAX_IO_DEGREE:
            raise DataError(
                f"degrees must be integers from 1 to {MAX_IO_DEGREE} (1 is the linear part, "
                f"which an input-output model always has), got {d!r} in {tuple(degs)!r}."
            )
    if len(set(degs)) != len(degs):
        raise DataError(f"degrees must not repeat a degree, got {tuple(degs)!r}.")
    if 1 not in degs:
        new = (1, *sorted(int(d) for d in degs))
        warnings.warn(
            f"degrees={tuple(degs)!r} is the old spelling: degrees now lists the linear part "
            f"too, as TaylorModel's does. Read as degrees={new!r}; write that, since the old "
            "spelling goes in the next version.",
            FutureWarning,
            stacklevel=4,
        )
    return tuple(sorted(int(d) for d in degs if d != 1))


def check_settings(model: Any, internal: bool = False) -> Settings:
    """Check the estimator's parameters (one line naming a bad one); return `Settings`
    (``internal``: the linear part from an even output's internal signal)."""
    if model.structure not in ("auto", "state", "lagged"):
        raise DataError(f"structure must be 'auto', 'state' or 'lagged', got {model.structure!r}.")
    structure = "lagged" if model.structure == "lagged" else "state"  # "auto" starts so
    if model.time not in ("discrete", "continuous"):
        raise DataError(f"time must be 'discrete' or 'continuous', got {model.time!r}.")
    if model.structure == "lagged" and model.time != "discrete":
        raise DataError("The lagged form is a discrete-time form; use time='discrete'.")
    taylor = _degrees(model.degrees)
    n = model.n_states
    if not (n == "auto" or (_is_int(n) and n >= 1)):
        raise DataError(f"n_states must be a positive integer or 'auto', got {n!r}.")
    lags = model.lags
    if model.structure == "lagged" and (
        not isinstance(lags, Sequence)
        or len(lags) != 2
        or not all(_is_int(v) and v >= 0 for v in lags)
        or lags[0] < 1
    ):
        raise DataError(f"lags must be (na >= 1, nb >= 0) integers, got {lags!r}.")
    frac = model.validation_fraction
    if isinstance(frac, bool) or not isinstance(frac, int | float) or not 0.05 <= frac <= 0.5:
        raise DataError(f"validation_fraction must be between 0.05 and 0.5, got {frac!r}.")
    mo = model.max_order
    if not (mo == "auto" or (_is_int(mo) and mo >= 1)):
        raise DataError(f"max_order must be a positive integer or 'auto', got {mo!r}.")
    for name in ("max_iter", "patience", "substeps"):
        v = getattr(model, name)
        if not _is_int(v) or v < (0 if name == "max_iter" else 1):
            raise DataError(f"{name} must be a positive integer, got {v!r}.")
    for name, least in (("block_rows", 2), ("window", 2)):
        v = getattr(model, name)
        if v is not None and (not _is_int(v) or v < least):
            raise DataError(f"{name} must be an integer of at least {least} (or None), got {v!r}.")
    if model.term_selection not in ("frols", None):
        raise DataError(f"term_selection must be 'frols' or None, got {model.term_selection!r}.")
    branches = getattr(model, "branches", None)
    if branches is None or (isinstance(branches, str) and branches == "auto"):
        branches = branches or ()
    else:
        try:
            branches = check_branch_kinds(branches)
        except (TypeError, ValueError) as exc:
            raise DataError(f"branches: {exc}") from None
    nlo = getattr(model, "nonlinear_output", False)
    if isinstance(nlo, str) and nlo == "auto":
        nlo = False  # the linear map first; `taylorid.latent._output` tries the Taylor one
    elif not isinstance(nlo, bool | np.bool_):
        raise DataError(f"nonlinear_output must be 'auto', True or False, got {nlo!r}.")
    hysteresis = getattr(model, "hysteresis", False)
    if isinstance(hysteresis, str) and hysteresis == "auto":
        hysteresis = structure == "state"  # the lagged form has no latent state to add
    elif not isinstance(hysteresis, bool | np.bool_):
        raise DataError(f"hysteresis must be 'auto', True or False, got {hysteresis!r}.")
    elif hysteresis and structure != "state":
        raise DataError("hysteresis applies to the state form (structure='state').")
    prune = getattr(model, "prune", True)
    if not isinstance(prune, bool | np.bool_):
        raise DataError(f"prune must be True or False, got {prune!r}.")
    c = model.stress_factor
    if c is not None and (isinstance(c, bool) or not isinstance(c, int | float) or not c > 0):
        raise DataError(f"stress_factor must be a positive number or None, got {c!r}.")
    budget = getattr(model, "time_budget", None)
    if budget is not None and (
        isinstance(budget, bool)
        or not isinstance(budget, int | float)
        or not (np.isfinite(budget) and budget > 0)
    ):
        raise DataError(
            f"time_budget must be a positive number of seconds or None, got {budget!r}."
        )
    return Settings(
        n_states=n if n == "auto" else int(n),
        taylor_degrees=taylor,
        structure=structure,
        lags=(int(lags[0]), int(lags[1])) if structure == "lagged" else (4, 4),
        feedthrough=bool(model.feedthrough),
        nonlinear_output=bool(nlo),
        term_selection=model.term_selection,
        include_bias=bool(model.include_bias),
        time=model.time,
        substeps=int(model.substeps),
        block_rows=None if model.block_rows is None else int(model.block_rows),
        window=None if model.window is None else int(model.window),
        max_iter=int(model.max_iter),
        patience=int(model.patience),
        validation_fraction=float(frac),
        max_order=mo if mo == "auto" else int(mo),
        stress_factor=None if c is None else float(c),
        extra_terms=tuple(getattr(model, "extra_terms", None) or ()),
        branches=branches,
        hysteresis=bool(hysteresis),
        prune=bool(prune),
        time_budget=None if budget is None else float(budget),
        internal_start=bool(internal),
    )
