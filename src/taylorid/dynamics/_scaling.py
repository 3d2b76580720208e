"""`Scaling`: the affine map between the user's units and a model's coordinates.

One object serves the system and the estimators that fit it: the fit scales its
records with it, the system reads and writes user units through it, and the model
file stores it once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..files._modelfile import Fields

__all__ = ["Scaling"]


@dataclass(frozen=True)
class Scaling:
    """Model coordinates ``(u - u_offset) / u_scale`` and ``(y - y_offset) / y_scale``.

    Examples
    --------
    >>> s = Scaling(np.array([1.0]), np.array([2.0]), np.array([0.0]), np.array([10.0]))
    >>> s.scale_u(np.array([[3.0]])).tolist(), s.unscale_y(np.array([[0.5]])).tolist()
    ([[1.0]], [[5.0]])
    """

    u_offset: np.ndarray
    u_scale: np.ndarray
    y_offset: np.ndarray
    y_scale: np.ndarray

    def __post_init__(self) -> None:
        for name in ("u_offset", "u_scale", "y_offset", "y_scale"):
            a = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            if not np.all(np.isfinite(a)):
                raise ValueError(f"Scaling {name} must be finite; got {a.tolist()}.")
            object.__setattr__(self, name, a)
        if self.u_offset.shape != self.u_scale.shape or self.y_offset.shape != self.y_scale.shape:
            raise ValueError("Scaling offsets and scales must have one entry per signal.")
        if np.any(self.u_scale <= 0) or np.any(self.y_scale <= 0):
            raise ValueError("Scaling scales must be positive.")

    @classmethod
    def identity(cls, m: int, p: int) -> Scaling:
        """The user's units as they are: offsets 0, scales 1."""
        return cls(np.zeros(m), np.ones(m), np.zeros(p), np.ones(p))

    def scale_u(self, u: np.ndarray) -> np.ndarray:
        """User inputs to model coordinates."""
        return (u - self.u_offset) / self.u_scale

    def scale_y(self, y: np.ndarray) -> np.ndarray:
        """User outputs to model coordinates."""
        return (y - self.y_offset) / self.y_scale

    def unscale_y(self, ys: np.ndarray) -> np.ndarray:
        """Model outputs to the user's units."""
        return ys * self.y_scale + self.y_offset

    def to_dict(self) -> dict[str, Any]:
        """The four vectors as JSON lists."""
        return {
            k: getattr(self, k).tolist() for k in ("u_offset", "u_scale", "y_offset", "y_scale")
        }

    @classmethod
    def read(cls, r: Fields, m: int, p: int) -> Scaling:
        """The scaling a file's fields hold (``m`` inputs, ``p`` outputs), each checked."""
        v = {k: r.array(k, (w,)) for k, w in (("u_offset", m), ("u_scale", m))}
        v.update({k: r.array(k, (p,)) for k in ("y_offset", "y_scale")})
        for k in ("u_scale", "y_scale"):
            if np.any(v[k] <= 0):
                raise r.fail(k, "must hold positive scales.")
        return cls(**v)
