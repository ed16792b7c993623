"""Argument checks shared by the fits: ValueErrors that name the argument."""

from __future__ import annotations

import math

import numpy as np


def check_image(image) -> np.ndarray:
    """The observation as a float64 ``(M, M)`` array, or a ValueError naming the problem."""
    try:
        a = np.asarray(image, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError("image must be a numeric array") from None
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"image must be a square (M, M) array, got shape {a.shape}")
    if a.shape[0] < 16:
        raise ValueError(f"image must be at least 16 x 16 pixels, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("image contains NaN or inf")
    if not np.any(a != 0):
        raise ValueError("image is all zero: nothing to fit")
    if a.mean() <= 0:
        raise ValueError(f"image must have a positive mean (irradiance), got mean {a.mean():.3g}")
    return a


def check_scalar(name, value):
    number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if not (number and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)
