"""What makes the bound guarantee strict: the paper's eq. (12) assumes static bounds and continuous time.

Three additions, each reducing to the paper when bounds are static, wide and the step is small:

* :func:`inward_rates` and :func:`self_motion_limit`: when a bound moves inwards at rate ``r``, the
  dead-zone edge must sit ``(xbar + r) / K_p`` inside it, and a region narrower than ``2 xbar / K_p``
  leaves room for a proportionally smaller self-motion only.
* :func:`step_ahead_limits`: the free-direction command is clamped so that the linearised next error
  lies inside the next step's bounds (the discrete step explicitly).
* The control step verifies the command with the exact forward kinematics of the next configuration and
  scales the self-motion back when the prediction leaves the bounds (:mod:`bfr_gym.control.step`).

Each function acts on one free direction (scalars), as the control step calls it.
"""

from __future__ import annotations

from bfr_gym.core.jit import jit

#: Slack of the bound check on the predicted next pose [m, rad]: round-off only.
CHECK_SLACK = 1e-12
#: Bisection steps when the self-motion must be scaled back: resolution 2^-10 of q̇_n.
SCALE_BISECTION_STEPS = 10
#: Newton corrections of the free-direction command when even the command without self-motion misses.
NEWTON_CORRECTIONS = 3


@jit
def inward_rates(lower: float, upper: float, next_lower: float, next_upper: float, dt: float) -> tuple[float, float]:
    """Speeds at which the error bounds ``[lower, upper]`` [m or rad] move inwards over one step ``dt`` [s]
    to ``[next_lower, next_upper]``: ``(rate_lower, rate_upper)`` [m/s or rad/s], each ``>= 0``."""
    return max(0.0, (next_lower - lower) / dt), max(0.0, (upper - next_upper) / dt)


@jit
def self_motion_limit(
    lower: float, upper: float, limit: float, kp: float, rate_lower: float, rate_upper: float
) -> float:
    """Largest symmetric saturation ``xbar`` (eq. 11) in ``[0, limit]`` [m/s or rad/s] that leaves a non-empty
    dead-zone ``[lower + (xbar + rate_lower) / K_p, upper - (xbar + rate_upper) / K_p]``: ``xbar <=
    (K_p (upper - lower) - rate_lower - rate_upper) / 2``."""
    return min(max(0.5 * (kp * (upper - lower) - rate_lower - rate_upper), 0.0), limit)


@jit
def collapse_inverted(lower_edge: float, upper_edge: float) -> tuple[float, float]:
    """A dead-zone inverted by bounds moving in faster than ``K_p`` can follow, shrunk to its midpoint:
    ``(lower_edge, upper_edge)`` with ``lower_edge <= upper_edge`` [m or rad]."""
    if lower_edge > upper_edge:
        middle = 0.5 * (lower_edge + upper_edge)
        return middle, middle
    return lower_edge, upper_edge


@jit
def step_ahead_limits(
    error: float, desired_velocity: float, next_lower: float, next_upper: float, dt: float
) -> tuple[float, float]:
    """Range of the free direction's task velocity [m/s or rad/s] that keeps the linearised next error
    ``e+ = e + dt (v_d - xdot_c)`` inside the next bounds ``[next_lower, next_upper]`` [m or rad]:
    ``v_d + (e - next_upper) / dt <= xdot_c <= v_d + (e - next_lower) / dt``. Returns ``(lowest, highest)``."""
    return desired_velocity + (error - next_upper) / dt, desired_velocity + (error - next_lower) / dt
