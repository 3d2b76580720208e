"""The `TaylorSystem` of a fitted `TaylorModel`: its coefficients as a state-space structure.

The kept basis columns (``support_``) are the free entries of ``F`` (and ``G``);
without an output equation the outputs are the measured states (``y = x``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..basis._library import MonomialLibrary
from ..dynamics._system import TaylorSystem
from ..structures import StateSpaceStructure

__all__ = ["cached_system", "measured_system"]


def measured_system(model: Any) -> TaylorSystem:
    """The fitted dynamics of a measured-state estimator (``model`` is fitted)."""
    lib, support = model.library_, model.support_
    n, m, q = model.n_states_, model.n_inputs_, model.n_outputs_
    F = np.zeros((n, lib.n_output_features_))
    F[:, support] = model.coef_
    free_f = np.broadcast_to(support, F.shape).copy()
    if model.coef_output_ is not None:
        lib_g, G = lib, np.zeros((q, lib.n_output_features_))
        G[:, support] = model.coef_output_
        free_g = np.broadcast_to(support, G.shape).copy()
        outputs = list(model.output_names_)
    else:  # the measured states are the outputs
        lib_g = MonomialLibrary((1,)).build(n + m)
        G = np.zeros((n, n + m))
        G[:, :n] = np.eye(n)
        free_g = np.zeros(G.shape, dtype=bool)
        outputs = list(model.state_names_)
    structure = StateSpaceStructure(
        n, m, len(outputs), lib, lib_g, F, G, free_f, free_g,
        continuous=model.time == "continuous",
    )  # fmt: skip
    return TaylorSystem(
        structure,
        structure.pack(F, G),
        input_names=model.input_names_,
        output_names=outputs,
        state_names=model.state_names_,
        time=model.time,
        dt=None,
        state_scale=model.state_scale_,
        output_equation=model.coef_output_ is not None,
    )


def cached_system(model: Any) -> TaylorSystem:
    """``model``'s system, rebuilt only when its coefficients, names or sampling change.

    `f` and `g` are called thousands of times by an integrator; the structure is
    built once per set of coefficients (a refinement's new ``coef_`` is a change).
    """
    arrays = (model.coef_, model.coef_output_, model.support_, model.state_scale_)
    key = (
        *(None if a is None else np.asarray(a).tobytes() for a in arrays),
        model.time,
        tuple(model.state_names_),
        tuple(model.input_names_),
    )
    cached = model.__dict__.get("_system_cache")
    if cached is not None and cached[0] == key:
        return cached[1]
    system = measured_system(model)
    model.__dict__["_system_cache"] = (key, system)
    return system
