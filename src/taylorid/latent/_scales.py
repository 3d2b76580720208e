"""The scales of an input-output fit's signals: mean and deviation, robust to a few samples.

`spread` gives every column's centre and deviation (scaled, so that 1e300 does not
overflow), refuses a constant column by name, and, where a few samples dominate a
deviation (a spike, a glitch), scales by the others' (`robust_spread`) with a warning
naming the row. `check_distinct` refuses an output that is one of the inputs.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..exceptions import DataError, OutlierWarning

__all__ = [
    "CONSTANT",
    "OUTLIER_RATIO",
    "OUTLIER_REFUSE",
    "OUTLIER_SHARE",
    "check_distinct",
    "robust_spread",
    "spread",
]


#: A column whose deviation is below this fraction of its largest magnitude is constant
#: to working precision (rounding of a constant gives about 1e-16): nothing to identify.
CONSTANT = 1e-12


def check_distinct(U: np.ndarray, Y: np.ndarray, u_names: list, y_names: list) -> None:
    """Refuse an output that is one of the inputs: the model would be the identity."""
    for i in range(U.shape[1]):
        for j in range(Y.shape[1]):
            if np.array_equal(U[:, i], Y[:, j]):
                raise DataError(
                    f"Input {u_names[i]!r} and output {y_names[j]!r} are the same signal: the "
                    "model would be the identity. Give the output another column."
                )


def spread(a: np.ndarray, names: list[str], what: str) -> tuple[np.ndarray, np.ndarray]:
    """Mean and deviation of every column, computed scaled so that 1e300 does not overflow.

    A constant column (deviation within `CONSTANT` of its magnitude, whatever its
    scale: a signal of size 1e-200 that varies is not constant) is refused by name.
    """
    top = np.abs(a).max(axis=0)
    with np.errstate(over="ignore", invalid="ignore"):
        mean, std = a.mean(axis=0), a.std(axis=0)
    # near 1e308 the squares overflow, near 1e-200 they underflow: those columns again, scaled
    big = ~(np.isfinite(mean) & np.isfinite(std)) | ~(std > CONSTANT * top)
    if big.any():
        s = np.where(top > 0, top, 1.0)
        mean = np.where(big, (a / s).mean(axis=0) * s, mean)
        std = np.where(big, (a / s).std(axis=0) * s, std)
    flat = np.flatnonzero(~(std > CONSTANT * top))
    if flat.size:
        k = flat[0]
        why = "it excites nothing; leave it out" if what == "Input" else "nothing to identify"
        raise DataError(
            f"{what} {names[k]!r} is constant in the estimation data (value {mean[k]:.6g}): {why}."
        )
    for k in range(a.shape[1]):
        robust = robust_spread(a[:, k], std[k], names[k], what)
        if robust is not None:
            mean[k], std[k] = robust
    return mean, std


#: A signal's spread is "dominated" when its deviation exceeds this many times the
#: deviation of the same signal without its `OUTLIER_SHARE` most distant samples.
OUTLIER_RATIO = 10.0
#: The share of samples (at least one) left out to judge whether a few dominate.
OUTLIER_SHARE = 1e-3
#: A sample this many of the others' deviations from their median is refused: in the
#: model's coordinates it would be 1e6 where the rest are about 1 (a cubic term 1e18),
#: and no simulation of it means anything.
OUTLIER_REFUSE = 1e6


def robust_spread(col: np.ndarray, std: float, name: str, what: str) -> tuple[float, float] | None:
    """The centre and deviation without the few samples that dominate ``std``, or ``None``.

    A spike (one sample of 1e300, a sensor glitch) would set the scale alone and
    squash every other sample to 0. The test is a trimmed deviation: without the
    `OUTLIER_SHARE` of samples farthest from the median, the deviation must not fall
    by more than `OUTLIER_RATIO`. A signal that is mostly constant with rare pulses
    (nothing left to scale by) keeps its own deviation. Either way the samples are
    named in an `OutlierWarning`; one past `OUTLIER_REFUSE` deviations is refused.
    """
    K = len(col)
    k = max(1, int(np.ceil(OUTLIER_SHARE * K)))
    if K < 20 * k:
        return None
    med = float(np.median(col))
    dist = np.abs(col - med)
    far = np.argpartition(dist, K - k)[K - k :]
    keep = np.ones(K, dtype=bool)
    keep[far] = False
    rest = col[keep]
    top = float(np.abs(rest).max()) or 1.0
    rest_std = float((rest / top).std() * top)
    if not (std > OUTLIER_RATIO * rest_std):
        return None
    worst = int(far[np.argmax(dist[far])])
    used = rest_std > CONSTANT * top
    if used and dist[worst] > OUTLIER_REFUSE * rest_std:
        raise DataError(
            f"{what} {name!r} holds {col[worst]:.6g} at row {worst}, {dist[worst] / rest_std:.3g} "
            f"times the deviation of its other samples: a glitch, not a signal a model can "
            f"follow. Remove or repair that row."
        )
    if used:
        k = int(np.count_nonzero(np.abs(col - rest.mean()) > OUTLIER_RATIO * rest_std))
    how = (
        f"scaled by the deviation of the others ({rest_std:.4g}) instead of {std:.4g}"
        if used
        else "the others are constant, so its own deviation is kept"
    )
    warnings.warn(
        f"{what} {name!r}: {k} sample(s) dominate its spread (the farthest at row {worst}, "
        f"value {col[worst]:.6g}); {how}. A spike or a glitch? Remove or repair those rows.",
        OutlierWarning,
        stacklevel=2,  # the fit re-raises it at the caller's line
    )
    return (float(rest.mean()), rest_std) if used else None
