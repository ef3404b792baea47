"""Argument checks shared by all engines.

Every public engine function checks its arguments up front with these helpers, so that bad input
raises :class:`engines.data.DataError` with a message that names the argument, says what is wrong
and what would be accepted.
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from collections.abc import Callable, Iterable
from typing import Any, Literal, overload
from .types import ComplexArray, FloatArray, Seed

class DataError(ValueError):
    """Invalid input to an engine.

    The message names the argument, says what is wrong and what would be accepted. Defined here,
    below every engine (the checks raise it), and public as ``engines.data.DataError``.
    """


#: largest number of samples / frequencies any engine accepts (memory bound, see RELIABILITY)
MAX_SAMPLES = 50_000_000
#: largest polynomial order / number of parameters per polynomial any engine accepts
MAX_ORDER = 500


def as_int(name: str, value: Any, minimum: int = 0, maximum: int = MAX_ORDER) -> int:
    """Return ``value`` as an int in ``[minimum, maximum]`` or raise DataError."""
    if type(value) is int and minimum <= value <= maximum:
        return value    # the common case without the ABC isinstance checks (bool is not int here)
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, np.integer)):
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        else:
            raise DataError(f"{name} must be an integer from {minimum} to {maximum}, got {value!r}")
    value = int(value)
    if not minimum <= value <= maximum:
        raise DataError(f"{name} must be an integer from {minimum} to {maximum}, got {value}")
    return value


def as_float(name: str, value: Any, minimum: float | None = None, maximum: float | None = None,
             strict_min: bool = False) -> float:
    """Return ``value`` as a finite float within the given bounds or raise DataError."""
    if (type(value) is float and math.isfinite(value) and (minimum is None or value > minimum
            or (value == minimum and not strict_min)) and (maximum is None or value <= maximum)):
        return value    # the common case: a finite python float within the bounds
    try:
        if isinstance(value, bool):
            raise TypeError
        out = float(value)
    except (TypeError, ValueError):
        raise DataError(f"{name} must be a real number, got {value!r}") from None
    if not np.isfinite(out):
        raise DataError(f"{name} must be finite, got {out}")
    if minimum is not None:
        if strict_min and out <= minimum:
            raise DataError(f"{name} must be greater than {minimum}, got {out}")
        if not strict_min and out < minimum:
            raise DataError(f"{name} must be at least {minimum}, got {out}")
    if maximum is not None and out > maximum:
        raise DataError(f"{name} must be at most {maximum}, got {out}")
    return out


@overload
def as_real_array(name: str, value: Any, ndim: int | tuple[int, ...] | None = None, min_len: int = 0,
                  allow_none: Literal[False] = False, atleast_1d: bool = False) -> FloatArray: ...
@overload
def as_real_array(name: str, value: Any, ndim: int | tuple[int, ...] | None = None, min_len: int = 0,
                  allow_none: bool = False, atleast_1d: bool = False) -> FloatArray | None: ...
def as_real_array(name: str, value: Any, ndim: int | tuple[int, ...] | None = None, min_len: int = 0,
                  allow_none: bool = False, atleast_1d: bool = False) -> FloatArray | None:
    """Return ``value`` as a finite float64 array or raise DataError.

    ``ndim`` may be an int or a tuple of accepted dimensions; ``atleast_1d`` turns a scalar into
    a one-element array (like ``np.atleast_1d``, but ragged input still gives a DataError).
    """
    if value is None:
        if allow_none:
            return None
        raise DataError(f"{name} is required (an array of real numbers), got None")
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise DataError(f"{name} must be an array of real numbers ({exc})") from None
    if atleast_1d and arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.dtype == object or arr.dtype.kind not in "biuf":
        if arr.dtype.kind == "c":
            raise DataError(f"{name} must be real, got complex values")
        raise DataError(f"{name} must be an array of real numbers, got dtype {arr.dtype}")
    if arr.size > MAX_SAMPLES * 4:
        raise DataError(f"{name} has {arr.size} elements; at most {MAX_SAMPLES * 4} are accepted")
    arr = arr.astype(float, copy=True)
    if ndim is not None:
        dims = (ndim,) if isinstance(ndim, int) else tuple(ndim)
        if arr.ndim not in dims:
            raise DataError(f"{name} must have {' or '.join(map(str, dims))} dimension(s), got shape {arr.shape}")
    if arr.ndim and arr.shape[0] < min_len:
        raise DataError(f"{name} must have at least {min_len} rows/samples, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr.ravel()))[0])
        raise DataError(f"{name} contains NaN or inf (first at flat index {bad}); only finite values are accepted")
    return arr


def as_complex_array(name: str, value: Any) -> ComplexArray:
    """Return ``value`` as a finite complex128 array or raise DataError."""
    try:
        arr = np.asarray(value)
    except Exception as exc:
        raise DataError(f"{name} must be an array of complex numbers ({exc})") from None
    if arr.dtype == object or arr.dtype.kind not in "biufc":
        raise DataError(f"{name} must be an array of numbers, got dtype {arr.dtype}")
    if arr.size > MAX_SAMPLES:
        raise DataError(f"{name} has {arr.size} elements; at most {MAX_SAMPLES} are accepted")
    arr = arr.astype(complex, copy=True)
    if not np.all(np.isfinite(arr)):
        raise DataError(f"{name} contains NaN or inf; only finite values are accepted")
    return arr


def as_choice(name: str, value: Any, choices: Iterable[Any]) -> Any:
    """Return ``value`` if it is one of ``choices`` (strings compared case-insensitively)."""
    if isinstance(value, str):
        low = value.lower()
        for c in choices:
            if isinstance(c, str) and c.lower() == low:
                return c
    elif not isinstance(value, np.ndarray):
        try:
            if value in choices:
                return value
        except (TypeError, ValueError):  # unhashable / array-like values compare badly
            pass
    raise DataError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")


def as_callable(name: str, value: Any, allow_none: bool = True) -> Callable[..., Any] | None:
    if value is None and allow_none:
        return None
    if not callable(value):
        raise DataError(f"{name} must be callable or None, got {type(value).__name__}")
    return value


def as_rng(seed: Seed) -> np.random.Generator:
    """Return a :class:`numpy.random.Generator` for ``seed`` (None, int or Generator)."""
    if seed is None:
        return np.random.default_rng()
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, (numbers.Integral, np.integer)) and not isinstance(seed, bool):
        if int(seed) < 0:
            raise DataError(f"seed must be a non-negative integer, got {seed}")
        return np.random.default_rng(int(seed))
    raise DataError(f"seed must be None, a non-negative int or a numpy.random.Generator, got {type(seed).__name__}")
