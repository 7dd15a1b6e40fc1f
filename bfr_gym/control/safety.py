"""What makes the bound guarantee strict: the paper's eq. (12) assumes static bounds and continuous time.

Three additions, each reducing to the paper when bounds are static, wide and the step is small:

* :func:`inward_rates` and :func:`self_motion_limit`: when a bound moves inwards at rate ``r``, the
  dead-zone edge must sit ``(xbar + r) / K_p`` inside it, and a region narrower than ``2 xbar / K_p``
  leaves room for a proportionally smaller self-motion only.
* :func:`step_ahead_limits`: the free-direction command is clamped so that the linearised next error
  lies inside the next step's bounds (the discrete step explicitly).
* The controller verifies the step with the exact forward kinematics of the next configuration and
  scales the self-motion back when the prediction leaves the bounds (see ``BoundedRedundancyController``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Slack of the bound check on the predicted next pose [m, rad]: round-off only.
CHECK_SLACK = 1e-12
#: Bisection steps when the self-motion must be scaled back: resolution 2^-10 of q̇_n.
SCALE_BISECTION_STEPS = 10
#: Newton corrections of the free-direction command when even the command without self-motion misses.
NEWTON_CORRECTIONS = 3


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
