"""Input checks shared by the localization functions: bad input raises ``ValueError`` naming it."""

from __future__ import annotations

import numpy as np


def as_array(value, name: str, *, trailing: tuple[int, ...] = (), finite: bool = True) -> np.ndarray:
    """``value`` as a float64 array whose last axes are ``trailing``; NaN/inf rejected if ``finite``."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a numeric array, got {type(value).__name__}") from None
    if trailing and (array.ndim < len(trailing) or array.shape[array.ndim - len(trailing):] != trailing):
        want = "(..., " + ", ".join(map(str, trailing)) + ")"
        raise ValueError(f"{name}: expected shape {want}, got {array.shape}")
    if finite and not np.isfinite(array).all():
        raise ValueError(f"{name}: contains NaN or infinite values")
    return array


def nonnegative(array: np.ndarray, name: str) -> np.ndarray:
    if np.any(array < 0):
        raise ValueError(f"{name}: variances must be >= 0")
    return array


def broadcast_leading(name_a: str, a_lead: tuple[int, ...], name_b: str, b_lead: tuple[int, ...]) -> tuple[int, ...]:
    try:
        return np.broadcast_shapes(a_lead, b_lead)
    except ValueError:
        raise ValueError(f"{name_a} {a_lead} and {name_b} {b_lead}: leading shapes do not broadcast") from None
