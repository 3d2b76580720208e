"""k-step-ahead prediction of a fitted `TaylorIOModel`: its observer and its noise model."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..dynamics._observer import predict_ahead
from ..exceptions import DataError
from ..utils._validation import as_2d

__all__ = ["PROCESS_SHARE", "noise_covariances", "predict_k_step"]

#: The observer's process noise as a share of its measurement noise (see
#: `noise_covariances`): on a model that simulates its held-out data to 1e-10, 1 % keeps
#: the k-step prediction at the free run's accuracy; on noisy records it follows them.
PROCESS_SHARE = 1e-2


def noise_covariances(model: Any) -> tuple[np.ndarray, np.ndarray]:
    """The observer's process and measurement covariances, in scaled coordinates.

    ``R`` is the fit's held-out free-run mean squared error (model and
    measurement error together, per output); ``Q`` is `PROCESS_SHARE` of it
    per state and sample: a model chosen because it simulates well is
    trusted, but not blindly, so the filter keeps following the record.
    """
    diag = getattr(model, "diagnostics_", None) or {}
    mse = float(diag.get("held_out_mse", 1.0))
    r = max(mse if np.isfinite(mse) else 1.0, 1e-12)
    return PROCESS_SHARE * r * np.eye(model.n_states_), r * np.eye(model.n_outputs_)


def predict_k_step(model: Any, u: Any, y: Any, init_window: int | None, horizon: Any) -> np.ndarray:
    """Outputs (K, p) predicted ``horizon`` samples ahead (`TaylorIOModel.predict`).

    A tuple of horizons gives a dict ``{horizon: outputs}`` from one pass of the observer.
    """
    many = isinstance(horizon, tuple)
    for h in horizon if many else (horizon,):
        if isinstance(h, bool) or not isinstance(h, int | np.integer) or h < 1:
            raise DataError(f"horizon must be a whole number of samples (1 or more), got {h!r}.")
    if y is None:
        raise DataError("k-step prediction needs the measured outputs y (the past it uses).")
    U = as_2d(u, "u", allow_1d=True, names=model.input_names_)
    Y = as_2d(y, "y", allow_1d=True, names=model.output_names_, min_columns=1)
    if len(U) != len(Y):
        raise DataError(f"u has {len(U)} samples but y has {len(Y)}.")
    if U.shape[1] != model.n_inputs_:
        raise DataError(f"Expected {model.n_inputs_} input column(s), got {U.shape[1]}.")
    system = model.system_
    Us, Ys = system.scale_u(U), system.scale_y(Y)
    x0 = None
    if not system.is_lagged:  # latent states: the init window's estimate starts the filter
        x0 = model.initial_state(U, Y, int(init_window or model.min_init_window))
    Q, R = noise_covariances(model)
    hs = tuple(int(h) for h in horizon) if many else int(horizon)
    ys = predict_ahead(model.form_, model.theta_, Us, Ys, hs, Q=Q, R=R, x0=x0)
    return {h: system.unscale_y(v) for h, v in ys.items()} if many else system.unscale_y(ys)
