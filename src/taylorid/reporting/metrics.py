"""Validation metrics, per column of (N, n) arrays.

- ``rmse``: root mean square error.
- ``nrmse``: RMSE divided by the standard deviation of the measured signal
  (so 0 is perfect and 1 is as good as predicting the mean).
- ``fit_percent``: MATLAB ``compare``'s fit, ``100 (1 - ||y - yhat|| / ||y - mean(y)||)``.
- ``r2``: coefficient of determination, ``1 - SS_res / SS_tot``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fit_percent", "max_abs_error", "nrmse", "r2", "rmse"]


def _pair(y: np.ndarray, yhat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    y = np.asarray(y, dtype=np.float64)
    yhat = np.asarray(yhat, dtype=np.float64)
    if y.ndim == 1:
        y = y[:, None]
    if yhat.ndim == 1:
        yhat = yhat[:, None]
    if y.shape != yhat.shape:
        raise ValueError(f"measured and predicted shapes differ: {y.shape} vs {yhat.shape}.")
    return y, yhat


def rmse(y: np.ndarray, yhat: np.ndarray) -> np.ndarray:
    """Root mean square error per column.

    Examples
    --------
    >>> rmse(np.array([0.0, 0.0]), np.array([3.0, 4.0])).round(4).tolist()
    [3.5355]
    """
    y, yhat = _pair(y, yhat)
    return np.sqrt(np.mean((y - yhat) ** 2, axis=0))


def max_abs_error(y: np.ndarray, yhat: np.ndarray) -> np.ndarray:
    """Largest absolute error per column."""
    y, yhat = _pair(y, yhat)
    return np.max(np.abs(y - yhat), axis=0)


def nrmse(y: np.ndarray, yhat: np.ndarray) -> np.ndarray:
    """RMSE normalised by the standard deviation of the measured ``y``, per column.

    Examples
    --------
    >>> y = np.array([1.0, -1.0, 1.0, -1.0])
    >>> nrmse(y, 0 * y).tolist()
    [1.0]
    """
    y, yhat = _pair(y, yhat)
    sd = np.std(y, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(sd > 0, rmse(y, yhat) / np.where(sd > 0, sd, 1.0), np.inf)


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> np.ndarray:
    """MATLAB ``compare`` fit in percent: ``100 (1 - ||y - yhat|| / ||y - mean(y)||)``."""
    y, yhat = _pair(y, yhat)
    den = np.linalg.norm(y - y.mean(axis=0), axis=0)
    num = np.linalg.norm(y - yhat, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, 100.0 * (1.0 - num / np.where(den > 0, den, 1.0)), -np.inf)


def r2(y: np.ndarray, yhat: np.ndarray) -> np.ndarray:
    """Coefficient of determination per column."""
    y, yhat = _pair(y, yhat)
    ss_res = np.sum((y - yhat) ** 2, axis=0)
    ss_tot = np.sum((y - y.mean(axis=0)) ** 2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ss_tot > 0, 1.0 - ss_res / np.where(ss_tot > 0, ss_tot, 1.0), 0.0)
