"""The agent's actions as the controller takes them: checked, clipped to [-1, 1], float64."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bfr_gym.errors import InputError

FloatArray = NDArray[np.float64]


def clipped(name: str, action: Any, shape: tuple[int, ...]) -> FloatArray:
    """``clip(action, -1, 1)`` as float64 of ``shape``: (7,) for one env, (n, 7) for a vector env's ``n``.

    Raises:
        InputError: for a ragged sequence, a non-real dtype, another shape, or NaN/inf (naming the entries).
    """
    try:
        values = np.asarray(action)
    except (TypeError, ValueError) as exc:  # ragged sequences
        raise InputError(f"{name} must be a real array of shape {shape}, got {action!r}") from exc
    if values.dtype.kind not in "iuf":  # bool, complex, strings and objects are no velocities
        raise InputError(f"{name} must hold real numbers (int or float), got dtype {values.dtype}: {action!r}")
    if values.shape != shape:
        raise InputError(f"{name} must have shape {shape}, got shape {values.shape}")
    # Huge finite values are clipped like any other. One env's seven numbers as Python floats (a numpy call
    # costs microseconds at this size), many envs' as arrays: the same min and max, so the same bits.
    if values.ndim == 1:
        items = values.tolist()
        if all(map(math.isfinite, items)):
            return np.array([min(max(x, -1.0), 1.0) for x in items], dtype=np.float64)
    elif np.isfinite(values).all():
        result: FloatArray = np.minimum(np.maximum(values.astype(np.float64), -1.0), 1.0)
        return result
    finite = np.isfinite(values)
    bad = np.argwhere(~finite) if values.ndim > 1 else np.flatnonzero(~finite)
    raise InputError(f"{name} must be finite; entries {bad.tolist()} are {values[~finite].tolist()}")
