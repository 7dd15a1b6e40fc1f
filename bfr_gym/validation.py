"""Checks for values coming from users (arrays, numbers, flags), with messages that say what is accepted."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bfr_gym.errors import ConfigurationError, InputError


def finite_array(name: str, value: ArrayLike, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """Return ``value`` as a new float64 array of exactly ``shape``, or raise :class:`InputError`.

    Nothing is reshaped, broadcast or clipped: a wrong shape or a NaN/inf entry is an error.
    """
    try:
        array = np.array(value, dtype=np.float64)  # a copy: later changes to the caller's array stay theirs
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric array of shape {shape}, got {value!r}") from exc
    if array.shape != shape:
        raise InputError(f"{name} must have shape {shape}, got shape {array.shape}")
    if math.isfinite(float(array.sum())):  # quick: a finite sum means finite entries (this is the hot path)
        return array
    bad = ~np.isfinite(array)  # or a sum that overflowed
    if bad.any():
        if array.ndim == 0:
            raise InputError(f"{name} must be finite, got {array.item()}")
        where = np.argwhere(bad).ravel().tolist()  # (row, column) pairs of a matrix
        raise InputError(f"{name} must be finite; entries {where} are {array[bad].tolist()}")
    return array


def real_array(name: str, value: ArrayLike, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """:func:`finite_array` that also refuses what is not a real number: booleans, strings, complex values
    and objects (numpy would cast those silently or lose the imaginary part)."""
    try:
        kind = np.asarray(value).dtype.kind
    except (TypeError, ValueError):  # ragged sequences
        kind = "O"
    if kind not in "iuf":
        raise InputError(f"{name} must hold real numbers (int or float) of shape {shape}, got {value!r}")
    return finite_array(name, value, shape)


def real_number(
    name: str, value: object, *, low: float, high: float = math.inf, low_inclusive: bool = False, unit: str = ""
) -> float:
    """``value`` as a float in ``(low, high]`` (``[low, high]`` with ``low_inclusive``), or raise
    :class:`ConfigurationError` naming the accepted range; booleans and strings are refused."""
    accepted = f"{'[' if low_inclusive else '('}{low:g}, {high:g}]{' ' + unit if unit else ''}"
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigurationError(f"{name} must be a real number in {accepted}, got {value!r}")
    number = float(value)
    above_low = number >= low if low_inclusive else number > low
    if not (math.isfinite(number) and above_low and number <= high):
        raise ConfigurationError(f"{name} must be a finite number in {accepted}, got {value!r}")
    return number


def boolean(name: str, value: object) -> bool:
    """``value`` if it is a bool (numpy's included), else :class:`ConfigurationError`: ``"no"`` is not False."""
    if not isinstance(value, (bool, np.bool_)):
        raise ConfigurationError(f"{name} must be True or False, got {value!r}")
    return bool(value)
