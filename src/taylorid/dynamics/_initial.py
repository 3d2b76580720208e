"""The initial-state estimator a `TaylorSystem` holds: its state from the first samples.

As deepSI's models hold their encoder, a fitted system starts itself from
measurements: `WindowEstimator` gives the (scaled) state that best explains an init
window of inputs and outputs. A structure whose state the window holds outright (the
lagged form's lag window, `Structure.measured_state`) reads it; otherwise the linear
model's Kalman smoother over the window gives a start and Gauss-Newton on the model's
own simulated outputs over the window refines it, with exact sensitivities.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..simulation._linear import LinearStateSpace, kalman_smoother
from ..simulation._windows import simulate_windows
from ..solvers._lm import levenberg_marquardt

__all__ = ["WindowEstimator"]

#: Gauss-Newton iterations of the window fit: a handful converge from the smoother's start.
WINDOW_ITERATIONS = 30


@dataclass
class WindowEstimator:
    """The state at sample 0 from an init window: smoother start, then Gauss-Newton.

    ``linear`` is the linear model the fit started from (scaled coordinates), whose
    smoother gives the start; without one the search starts at the origin.
    """

    linear: LinearStateSpace | None = None
    max_iter: int = WINDOW_ITERATIONS

    def estimate(
        self, structure: Any, theta: np.ndarray, U: np.ndarray, Y: np.ndarray, w: int
    ) -> np.ndarray:
        """The scaled state that best explains the first ``w`` samples of scaled ``U``, ``Y``."""
        held = structure.measured_state(U, Y, w)
        if held is not None:
            return np.asarray(held, dtype=float)
        if self.linear is not None:
            x0 = kalman_smoother(self.linear, U[:w], Y[:w])[0]
        else:
            x0 = np.zeros(0)
        x0 = np.r_[x0, np.zeros(structure.n - len(x0))]  # a hysteresis state starts at 0
        bound = 10.0 * max(float(np.abs(x0).max()) if x0.size else 0.0, 10.0)

        def fun(x: np.ndarray, jac: bool):
            ys, dx, _ = simulate_windows(
                structure, theta, x[None], U[None, :w], wrt_x0=jac, bound=bound
            )
            r = (ys[0] - Y[:w]).reshape(-1)
            return r, (dx[0].reshape(len(r), -1) if jac else None)

        x0, _ = levenberg_marquardt(fun, x0, max_iter=self.max_iter, patience=self.max_iter)
        return x0
