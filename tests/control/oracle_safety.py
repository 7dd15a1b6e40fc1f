"""Test oracle: the safety extensions (:mod:`bfr_gym.control.safety`) in numpy, on all free directions at once."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

def inward_rates(
    lower: FloatArray, upper: FloatArray, next_lower: FloatArray, next_upper: FloatArray, dt: float
) -> tuple[FloatArray, FloatArray]:
    """Speeds at which the error bounds move inwards over one step, 0 when they widen.

    Args:
        lower, upper: Error bounds now [m, rad], shape (k,).
        next_lower, next_upper: Error bounds one step later, shape (k,).
        dt: Control period [s].

    Returns:
        ``(rate_lower, rate_upper)`` [m/s, rad/s], each ``>= 0``, shape (k,).
    """
    return np.maximum(0.0, (next_lower - lower) / dt), np.maximum(0.0, (upper - next_upper) / dt)


def self_motion_limit(
    lower: FloatArray,
    upper: FloatArray,
    limit: FloatArray,
    kp: FloatArray,
    rate_lower: FloatArray,
    rate_upper: FloatArray,
) -> FloatArray:
    """Largest symmetric saturation ``xbar`` (eq. 11) that leaves a non-empty dead-zone.

    The dead-zone ``[lower + (xbar + rate_lower) / K_p, upper - (xbar + rate_upper) / K_p]`` is non-empty
    for ``xbar <= (K_p (upper - lower) - rate_lower - rate_upper) / 2``.

    Returns:
        ``xbar`` in ``[0, limit]`` [m/s, rad/s], shape (k,).
    """
    room = 0.5 * (kp * (upper - lower) - rate_lower - rate_upper)
    result: FloatArray = np.clip(room, 0.0, limit)
    return result


def collapse_inverted(lower_edge: FloatArray, upper_edge: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Where a dead-zone is inverted (bounds moving in faster than ``K_p`` can follow), shrink it to its midpoint.

    Returns:
        ``(lower_edge, upper_edge)`` with ``lower_edge <= upper_edge``, shape (k,).
    """
    middle = 0.5 * (lower_edge + upper_edge)
    inverted = lower_edge > upper_edge
    return np.where(inverted, middle, lower_edge), np.where(inverted, middle, upper_edge)


def step_ahead_limits(
    error: FloatArray,
    desired_velocity: FloatArray,
    next_lower: FloatArray,
    next_upper: FloatArray,
    dt: float,
) -> tuple[FloatArray, FloatArray]:
    """Range of free-direction task velocities that keeps the linearised next error inside the next bounds.

    With ``e+ = e + dt (v_d - xdot_c)``, ``next_lower <= e+ <= next_upper`` holds for
    ``v_d + (e - next_upper) / dt <= xdot_c <= v_d + (e - next_lower) / dt``.

    Args:
        error: Free-direction error ``e`` now [m, rad], shape (k,).
        desired_velocity: Free-direction ``v_d`` [m/s, rad/s], shape (k,).
        next_lower, next_upper: Error bounds one step later [m, rad], shape (k,).
        dt: Control period [s].

    Returns:
        ``(lowest, highest)`` task velocity [m/s, rad/s], each shape (k,).
    """
    return desired_velocity + (error - next_upper) / dt, desired_velocity + (error - next_lower) / dt
