"""Small vector helpers of the simulated surgeon, bit for bit what numpy gives, faster on (3,) vectors [m]."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["Vec", "angle_between", "finite", "fraction_inside", "norm", "unit"]

Vec = NDArray[np.float64]


def norm(v: Vec) -> float:
    """``float(np.linalg.norm(v))``, bit for bit, without numpy's per-call overhead on (3,) vectors.

    For a float64 vector numpy computes the norm as ``sqrt(v.dot(v))``; so does this. Other arrays go to numpy.
    """
    if v.dtype == np.float64 and v.ndim == 1:
        return math.sqrt(v.dot(v))
    return float(np.linalg.norm(v))


def finite(v: Vec) -> bool:
    """``bool(np.all(np.isfinite(v)))``, on plain floats for a float64 vector (the per-tick input checks)."""
    if v.dtype == np.float64 and v.ndim == 1:
        return all(map(math.isfinite, v.tolist()))
    return bool(np.all(np.isfinite(v)))


def unit(v: Vec) -> Vec:
    """``v`` divided by its length; ``v`` itself when it is zero."""
    n = norm(v)
    return v / n if n > 0 else v


def fraction_inside(h: Vec, d: Vec, radius: float) -> float:
    """Largest s in [0, 1] with |h + s d| <= radius [m] (0 if h is already outside)."""
    a = float(d @ d)
    c = float(h @ h) - radius * radius
    if c > 0.0:
        return 0.0
    if a <= 0.0:
        return 1.0
    b = 2.0 * float(h @ d)
    s = (-b + math.sqrt(max(0.0, b * b - 4.0 * a * c))) / (2.0 * a)
    return min(1.0, max(0.0, s))


def angle_between(u: Vec, v: Vec) -> float:
    """The angle between ``u`` and ``v`` [rad]; 0 when either is zero."""
    nu, nv = norm(u), norm(v)
    if nu <= 0 or nv <= 0:
        return 0.0
    return math.acos(max(-1.0, min(1.0, float(u @ v) / (nu * nv))))
