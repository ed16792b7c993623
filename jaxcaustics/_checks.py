"""Argument checks shared by the library, the fits and the command line.

Every check raises a ``ValueError`` whose message starts with the argument's name, so a user
(and the CLI's one-line ``jaxcaustics: error: ...``) learns which argument is wrong. Checks on
*values* fire only on concrete values (Python/NumPy numbers and arrays, JAX arrays outside a
trace); inside ``jit``/``grad``/``vmap`` a traced value passes through unchecked (its shape and
dtype, known at trace time, are still checked).
"""

from __future__ import annotations

import math

import jax
import numpy as np

_NUMBERS = (int, float, np.integer, np.floating)


def concrete(x):
    """``x`` as a NumPy array when it is a concrete value, else None (traced)."""
    try:
        return np.asarray(x)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError, TypeError):
        return None


def _real_kind(name, v: np.ndarray):
    if v.dtype.kind == "c":
        raise ValueError(f"{name} must be real, got complex values")
    if v.dtype.kind not in "fiu":
        raise ValueError(f"{name} must be a real number, got {v.tolist()!r} (dtype {v.dtype})")


def positive(name: str, value, *, allow_zero: bool = False, scalar: bool = True) -> None:
    """``value`` (a scalar, or any array with ``scalar=False``) is finite and positive
    (non-negative with ``allow_zero``). Traced values pass."""
    v = concrete(value)
    if v is None:
        return
    if scalar and v.ndim != 0:
        raise ValueError(f"{name} must be a scalar, got shape {v.shape}")
    _real_kind(name, v)
    bad = ~np.isfinite(v) | ((v < 0) if allow_zero else (v <= 0))
    if np.any(bad):
        what = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{name} must be {what} and finite, got {v.tolist()!r}")


LENGTHS = (1e-6, 1e6)  # metres: the sizes and depths a scene may have (float32 keeps their squares finite)


def length(name: str, value) -> None:
    """A positive finite scalar length within ``LENGTHS`` (1 µm to 1000 km). Traced values pass."""
    positive(name, value)
    v = concrete(value)
    if v is not None and not LENGTHS[0] <= float(v) <= LENGTHS[1]:
        raise ValueError(f"{name} must be between {LENGTHS[0]:g} and {LENGTHS[1]:g} m, got {v.item()!r}")


def positive_number(name: str, value) -> float:
    """A static Python/NumPy number (not a bool, not an array, not traced) that is finite and
    positive, as a float."""
    if not (isinstance(value, _NUMBERS) and not isinstance(value, bool) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


def integer(name: str, value, minimum: int = 1) -> int:
    """A Python/NumPy integer (not a bool) ``>= minimum``, as an int."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        what = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return int(value)


def choice(name: str, value, options) -> None:
    """``value`` is one of ``options``."""
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"{name} must be one of {tuple(options)}, got {value!r}")


def instance(name: str, value, cls, expected: str) -> None:
    """``value`` is an instance of ``cls`` (the pipeline's abstract bases: no duck typing)."""
    if not isinstance(value, cls):
        raise ValueError(f"{name} must be {expected}, got {type(value).__name__}")


def vector(name: str, value, n: int = 3) -> None:
    """A real ``(n,)`` vector with finite entries (``(x, y, z)`` for ``n = 3``). A traced
    value's shape is checked, its entries are not."""
    v = concrete(value)
    shape = np.shape(value) if v is None else v.shape
    if shape != (n,):
        what = "a 3-vector (x, y, z)" if n == 3 else f"a vector of {n} numbers"
        raise ValueError(f"{name} must be {what}, got shape {shape}")
    if v is not None:
        _real_kind(name, v)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be finite, got {v.tolist()!r}")


def float_dtype(name: str, dtype) -> None:
    """An array dtype the library computes in: float32, float64, or an integer/bool type
    (converted to float). Complex, float16/bfloat16 and non-numeric dtypes are refused."""
    dt = np.dtype(dtype)
    if dt.kind == "c":
        raise ValueError(f"{name} must be real, got complex dtype {dt} (take .real or abs() first)")
    if dt.kind == "f" and dt.itemsize < 4 or dt.name == "bfloat16":
        raise ValueError(f"{name} must be float32 or float64, got {dt} (too few digits: convert with .astype(np.float32))")
    if dt.kind not in "fiub":
        raise ValueError(f"{name} must be a numeric array, got dtype {dt}")


def _real_array(name: str, value):
    """``value`` as an array (NumPy and JAX arrays as they are, anything else by ``np.asarray``)
    of a real dtype (:func:`float_dtype`)."""
    if not (hasattr(value, "shape") and hasattr(value, "dtype")):
        try:
            value = np.asarray(value)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a numeric array") from None
    float_dtype(name, value.dtype)
    return value


def array(name: str, value, *, ndim: int | None = None, square: bool = False, min_side: int = 0, finite: bool = True):
    """``value`` as an array (a NumPy or JAX array is returned as it is; anything else goes
    through ``np.asarray``), with a real dtype (:func:`float_dtype`), ``ndim`` dimensions
    (``square``: an ``(N, N)`` array), every side ``>= min_side``, and (``finite``, when
    concrete) no NaN or inf."""
    value = _real_array(name, value)
    shape = tuple(value.shape)
    if square and (len(shape) != 2 or shape[0] != shape[1]):
        raise ValueError(f"{name} must be a square (N, N) array, got shape {shape}")
    if ndim is not None and len(shape) != ndim:
        raise ValueError(f"{name} must be a {ndim}-D array, got shape {shape}")
    if min(shape, default=1) < min_side or 0 in shape:
        raise ValueError(f"{name} must have at least {max(min_side, 1)} samples per side, got shape {shape}")
    if finite:
        v = concrete(value)
        if v is not None and not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be finite (found NaN or inf)")
    return value


def image(value, name: str = "image", min_side: int = 16) -> np.ndarray:
    """An observed image: a concrete real ``(M, M)`` array, ``M >= min_side``, finite, not all
    zero and of positive mean (it is an irradiance); returned as float64."""
    value = _real_array(name, value)
    a = concrete(value)
    if a is None:
        raise ValueError(f"{name} must be a concrete array (it is fitted outside jit)")
    a = a.astype(np.float64)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"{name} must be a square (M, M) array, got shape {a.shape}")
    if a.shape[0] < min_side:
        raise ValueError(f"{name} must be at least {min_side} x {min_side} pixels, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    if not np.any(a != 0):
        raise ValueError(f"{name} is all zero: nothing to fit")
    if a.mean() <= 0:
        raise ValueError(f"{name} must have a positive mean (irradiance), got mean {a.mean():.3g}")
    return a


def comma_floats(name: str, text: str, n: int) -> tuple:
    """``n`` comma-separated finite numbers from a command-line string (e.g. ``--sun 0,0,-1``)."""
    try:
        v = tuple(float(t) for t in text.split(","))
    except ValueError:
        raise ValueError(f"{name} must be {n} comma-separated numbers, got {text!r}") from None
    if len(v) != n:
        raise ValueError(f"{name} must be {n} comma-separated numbers, got {text!r}")
    if not all(math.isfinite(x) for x in v):
        raise ValueError(f"{name} must be finite, got {text!r}")
    return v


def within(name: str, value, lo: float, hi: float, unit: str, source: str = "") -> None:
    """Every entry of ``value`` (a scalar or an array of any shape) is real, finite and in
    ``[lo, hi]`` (``unit`` and ``source``, the range's origin, go into the message). Traced
    values pass (their dtype is still checked)."""
    v = concrete(value)
    if v is None:
        float_dtype(name, value.dtype)
        return
    _real_kind(name, v)
    if v.size == 0:
        raise ValueError(f"{name} must not be empty")
    if not np.all(np.isfinite(v)) or np.any((v < lo) | (v > hi)):
        bad = v[~(np.isfinite(v) & (v >= lo) & (v <= hi))].ravel()[:4].tolist()
        where = f" ({source})" if source else ""
        raise ValueError(f"{name} must be between {lo:g} and {hi:g} {unit}{where}, got {bad!r}")


def wavelengths(name: str, value, lo: float, hi: float, source: str = "", *, need_concrete: bool = False):
    """A non-empty 1-D array of wavelengths (nm) in ``[lo, hi]`` (:func:`within`), as an array;
    ``need_concrete``: refuse a traced one (for what is computed from the values on the host)."""
    value = _real_array(name, value)
    if np.ndim(value) != 1 or np.shape(value)[0] == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array of wavelengths (nm), got shape {np.shape(value)}")
    if need_concrete and concrete(value) is None:
        raise ValueError(f"{name} must be concrete (not traced): the colour weights are computed from its values")
    within(name, value, lo, hi, "nm", source)
    return value
