"""Checks for arrays coming from users: shape and finiteness, with messages that say what is accepted."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bfr_gym.errors import InputError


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
        raise InputError(
            f"{name} must be finite; entries {np.argwhere(bad).ravel().tolist()} are {array[bad].tolist()}"
        )
    return array
