"""Test oracle: eqs. (5)-(12) of Žlajpah & Petrič (2019) in numpy (:mod:`bfr_gym.control.equations` is the library's).

Conventions: task-space vectors are 6-vectors ``(x, y, z, r_x, r_y, r_z)``: linear parts [m or m/s],
angular parts [rad or rad/s], all expressed in the same task frame as the Jacobian's rows. Joint
vectors have shape (7,) [rad or rad/s]. ``k`` is the number of free directions ``xi``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.rotations import quat_conjugate, quat_log, quat_multiply

FloatArray = NDArray[np.float64]


def joint_velocity(
    jacobian_pinv: FloatArray, jacobian: FloatArray, task_velocity: FloatArray, null_space_velocity: FloatArray
) -> FloatArray:
    """Eq. (5): ``qdot_c = J^# xdot_c + (I - J^# J) qdot_n``.

    Args:
        jacobian_pinv: ``J^#``, shape (7, 6).
        jacobian: ``J``, shape (6, 7).
        task_velocity: ``xdot_c`` [m/s, rad/s], shape (6,).
        null_space_velocity: ``qdot_n`` [rad/s], shape (7,).

    Returns:
        ``qdot_c`` [rad/s], shape (7,).
    """
    projected = null_space_velocity - jacobian_pinv @ (jacobian @ null_space_velocity)
    result: FloatArray = jacobian_pinv @ task_velocity + projected
    return result


def task_velocity(desired_velocity: FloatArray, kp: FloatArray | float, error: FloatArray) -> FloatArray:
    """Eq. (6): ``xdot_c = v_d + K_p e``.

    Args:
        desired_velocity: ``v_d`` [m/s, rad/s], shape (6,).
        kp: Diagonal of ``K_p`` [1/s], scalar or shape (6,).
        error: ``e`` (eq. 7) [m, rad], shape (6,).

    Returns:
        ``xdot_c`` [m/s, rad/s], shape (6,).
    """
    result: FloatArray = desired_velocity + kp * error
    return result


def pose_error(
    desired_position: FloatArray, desired_quat: FloatArray, position: FloatArray, quat: FloatArray
) -> FloatArray:
    """Eq. (7): ``e = [p_d - p; 2 log(Q_d Q^-1)]``, target minus actual, in world axes.

    The deviation of the robot from the path is ``-e``.

    Args:
        desired_position: ``p_d`` [m], shape (3,).
        desired_quat: ``Q_d``, unit quaternion (w, x, y, z), shape (4,).
        position: ``p`` [m], shape (3,).
        quat: ``Q``, unit quaternion (w, x, y, z), shape (4,).

    Returns:
        ``e`` [m, rad], shape (6,): the orientation part is the rotation vector of ``R_d R^T``
        (angle ``<= pi``).
    """
    rotation_error = 2.0 * quat_log(quat_multiply(desired_quat, quat_conjugate(quat)))
    return np.concatenate([desired_position - position, rotation_error])


def dead_zone(error: FloatArray, lower_edge: FloatArray, upper_edge: FloatArray) -> FloatArray:
    """Eq. (8): ``e_hat_i = e_i - ebar_i`` above the upper edge, ``e_i - e_under_i`` below the lower edge,
    0 in between; applied to the free directions only.

    Args:
        error: Free-direction components of ``e`` [m, rad], shape (k,).
        lower_edge: ``e_under`` [m, rad], shape (k,).
        upper_edge: ``ebar`` [m, rad], shape (k,), ``>= lower_edge``.

    Returns:
        ``e_hat`` [m, rad], shape (k,).
    """
    result: FloatArray = np.where(
        error > upper_edge, error - upper_edge, np.where(error < lower_edge, error - lower_edge, 0.0)
    )
    return result


def free_self_motion(
    jacobian: FloatArray,
    constrained_jacobian: FloatArray,
    constrained_pinv: FloatArray,
    null_space_velocity: FloatArray,
) -> FloatArray:
    """Eq. (9): ``xdot_A = J (I - J_A^# J_A) qdot_n``, the task velocity that ``qdot_n`` would cause if
    only the non-free directions were constrained.

    Because ``J_A`` is made of the non-free rows of ``J``, ``xdot_A`` is zero (to round-off, or to the
    damping near singularities) in every non-free direction.

    Args:
        jacobian: ``J``, shape (6, 7).
        constrained_jacobian: ``J_A``, the non-free rows of ``J``, shape (6 - k, 7).
        constrained_pinv: ``J_A^#``, shape (7, 6 - k).
        null_space_velocity: ``qdot_n`` [rad/s], shape (7,).

    Returns:
        ``xdot_A`` [m/s, rad/s], shape (6,).
    """
    projected = null_space_velocity - constrained_pinv @ (constrained_jacobian @ null_space_velocity)
    result: FloatArray = jacobian @ projected
    return result


def combined_task_velocity(
    desired_velocity: FloatArray, kp: FloatArray | float, dead_zone_error: FloatArray, saturated_self_motion: FloatArray
) -> FloatArray:
    """Eq. (10): ``xdot_c = v_d + K_p e_hat + sat(xdot_A)``.

    Args:
        desired_velocity: ``v_d`` [m/s, rad/s], shape (6,).
        kp: Diagonal of ``K_p`` [1/s], scalar or shape (6,).
        dead_zone_error: ``e_hat``: eq. (8) in the free directions, ``e`` elsewhere [m, rad], shape (6,).
        saturated_self_motion: ``sat(xdot_A)`` (eq. 11) in the free directions, 0 elsewhere, shape (6,).

    Returns:
        ``xdot_c`` [m/s, rad/s], shape (6,).
    """
    result: FloatArray = desired_velocity + kp * dead_zone_error + saturated_self_motion
    return result


def saturate(value: FloatArray, upper: FloatArray | float, lower: FloatArray | float) -> FloatArray:
    """Eq. (11): ``sat(a, a_max, a_min)``, element-wise clamp of ``a`` into ``[a_min, a_max]``.

    Args:
        value: ``a``, any shape.
        upper: ``a_max``, broadcastable to ``a``.
        lower: ``a_min``, broadcastable to ``a``, ``<= a_max``.
    """
    result: FloatArray = np.minimum(np.maximum(value, lower), upper)
    return result


def dead_zone_edges(
    error_lower: FloatArray,
    error_upper: FloatArray,
    saturation_lower: FloatArray,
    saturation_upper: FloatArray,
    kp: FloatArray | float,
) -> tuple[FloatArray, FloatArray]:
    """Eq. (12): ``ebar_i = xibar_i - xbar_i / K_p,i`` and ``e_under_i = xi_under_i - x_under_i / K_p,i``.

    At the bound the proportional pull-back ``K_p (e - ebar)`` then equals the largest self-motion, so
    the error stops there (continuous time, static bounds, symmetric saturation ``x_under = -xbar``).

    Args:
        error_lower: ``xi_under`` expressed on the error ``e`` [m, rad], shape (k,).
        error_upper: ``xibar`` expressed on the error ``e`` [m, rad], shape (k,).
        saturation_lower: ``x_under`` of eq. (11), ``<= 0`` [m/s, rad/s], shape (k,).
        saturation_upper: ``xbar`` of eq. (11), ``>= 0`` [m/s, rad/s], shape (k,).
        kp: ``K_p,i`` of the free directions [1/s], scalar or shape (k,).

    Returns:
        ``(e_under, ebar)`` [m, rad], each shape (k,).
    """
    return error_lower - saturation_lower / kp, error_upper - saturation_upper / kp
