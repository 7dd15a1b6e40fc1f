"""The controller of Žlajpah & Petrič (2019), one compiled function per equation (5-13).

These are what the control step (:mod:`bfr_gym.control.step`) runs; from Python they take and return the same
values (scalars for the element-wise equations). Conventions: task-space vectors are 6-vectors
``(x, y, z, r_x, r_y, r_z)``: linear parts [m or m/s], angular parts [rad or rad/s], in the task frame of the
Jacobian's rows. Joint vectors have shape (7,) [rad or rad/s]. The element-wise equations (8, 10-12) act on
one free direction ``xi_i`` at a time.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.jit import jit
from bfr_gym.core.linalg import apply_pinv, matvec
from bfr_gym.core.rotations import rotation_error_into

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@jit
def joint_velocity_into(
    task_velocity: FloatArray,
    projected_null_space_velocity: FloatArray,
    scale: float,
    explicit_pinv: FloatArray,
    implicit: bool,
    constrained: IntArray,
    free: IntArray,
    work: FloatArray,
    out: FloatArray,
) -> None:
    """Eq. (5): ``qdot_c = J^# xdot_c + scale (I - J^# J) qdot_n`` into ``out`` (7,) [rad/s].

    Args:
        task_velocity: ``xdot_c`` [m/s, rad/s], shape (6,).
        projected_null_space_velocity: ``(I - J^# J) qdot_n`` [rad/s], shape (7,).
        scale: Fraction of ``qdot_n`` kept, in [0, 1].
        explicit_pinv: ``J^#`` (7, 6), used when not ``implicit``.
        implicit: Apply ``J^+`` from the step's factorisation of the rows ordered ``[constrained, free]``
            (:func:`bfr_gym.core.linalg.factor`, in ``work``) instead.
    """
    if implicit:
        apply_pinv(task_velocity, constrained, free, out, work)
    else:
        matvec(explicit_pinv, task_velocity, out)
    for i in range(out.shape[0]):
        out[i] = out[i] + scale * projected_null_space_velocity[i]


@jit
def task_velocity(desired_velocity: float, kp: float, error: float) -> float:
    """Eq. (6): ``xdot_c = v_d + K_p e`` for one direction [m/s or rad/s]; ``K_p`` [1/s], ``e`` [m or rad]."""
    return desired_velocity + kp * error


@jit
def pose_error_into(
    desired_position: FloatArray, desired_quat: FloatArray, position: FloatArray, quat: FloatArray, out: FloatArray
) -> None:
    """Eq. (7): ``e = [p_d - p; 2 log(Q_d Q^-1)]``, target minus actual, world axes, into ``out`` (6,) [m, rad].

    ``p_d``, ``p`` [m] (3,); ``Q_d``, ``Q`` unit quaternions (w, x, y, z) (4,). The deviation of the robot from
    the path is ``-e``; the orientation part is the rotation vector of ``R_d R^T`` (angle ``<= pi``).
    """
    for i in range(3):
        out[i] = desired_position[i] - position[i]
    rotation_error_into(desired_quat, quat, out[3:])


@jit
def dead_zone(error: float, lower_edge: float, upper_edge: float) -> float:
    """Eq. (8): ``e_hat = e - ebar`` above the upper edge ``ebar``, ``e - e_under`` below the lower edge
    ``e_under``, 0 in between [m or rad] (a free direction; ``lower_edge <= upper_edge``)."""
    return error - upper_edge if error > upper_edge else (error - lower_edge if error < lower_edge else 0.0)


@jit
def free_self_motion(jacobian_row: FloatArray, constrained_projected: FloatArray) -> float:
    """Eq. (9): ``xdot_A = J (I - J_A^# J_A) qdot_n`` in one direction [m/s or rad/s].

    Args:
        jacobian_row: That direction's row of ``J`` (7,).
        constrained_projected: ``(I - J_A^# J_A) qdot_n`` [rad/s] (7,), ``J_A`` the non-free rows of ``J``;
            ``xdot_A`` is zero (to round-off, or to the damping near singularities) in every non-free direction.
    """
    acc = 0.0
    for i in range(jacobian_row.shape[0]):
        acc += jacobian_row[i] * constrained_projected[i]
    return acc


@jit
def combined_task_velocity(desired_velocity: float, kp: float, dead_zone_error: float, saturated: float) -> float:
    """Eq. (10): ``xdot_c = v_d + K_p e_hat + sat(xdot_A)`` for one direction [m/s or rad/s]: ``e_hat`` of
    eq. (8) (``e`` in non-free directions) [m or rad], ``sat(xdot_A)`` of eq. (11) (0 in non-free ones)."""
    return task_velocity(desired_velocity, kp, dead_zone_error) + saturated


@jit
def saturate(value: float, upper: float, lower: float) -> float:
    """Eq. (11): ``sat(a, a_max, a_min)``, the clamp of ``a`` into ``[a_min, a_max]`` (``a_min <= a_max``)."""
    return min(max(value, lower), upper)


@jit
def dead_zone_edges(
    error_lower: float, error_upper: float, saturation_lower: float, saturation_upper: float, kp: float
) -> tuple[float, float]:
    """Eq. (12): ``ebar = xibar - xbar / K_p`` and ``e_under = xi_under - x_under / K_p`` [m or rad].

    At the bound the proportional pull-back ``K_p (e - ebar)`` then equals the largest self-motion, so the
    error stops there (continuous time, static bounds, ``x_under = -xbar``).

    Args:
        error_lower, error_upper: ``xi_under``, ``xibar`` expressed on the error ``e`` [m or rad].
        saturation_lower, saturation_upper: ``x_under <= 0 <= xbar`` of eq. (11) [m/s or rad/s].
        kp: ``K_p`` of the direction [1/s].

    Returns:
        ``(e_under, ebar)``.
    """
    return error_lower - saturation_lower / kp, error_upper - saturation_upper / kp


def joint_limit_avoidance(
    q: FloatArray, lower: FloatArray, upper: FloatArray, critical_fraction: float, gain: FloatArray | float
) -> FloatArray:
    """Eq. (13): ``qdot_n,i = K_n,i (a q_max,i - q_i)`` above ``a q_max,i``, ``K_n,i (a q_min,i - q_i)``
    below ``a q_min,i``, 0 in between. A policy for ``qdot_n`` (numpy: also for batches of ``q``).

    The paper's limits are symmetric; here ``a q_max`` and ``a q_min`` are taken about mid-range,
    ``q_mid +- a (q_max - q_min) / 2``, which is the same for symmetric limits and keeps the band inside
    asymmetric ones (the Panda's elbow, -176 to -4 deg).

    Args:
        q: Joint positions [rad], shape (..., 7).
        lower: ``q_min`` [rad], shape (7,).
        upper: ``q_max`` [rad], shape (7,).
        critical_fraction: ``a`` in (0, 1]: the fraction of the range where avoidance starts (paper: 0.9).
        gain: ``K_n`` [1/s], scalar or shape (7,).

    Returns:
        ``qdot_n`` [rad/s], shape of ``q``.
    """
    mid, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
    high, low = mid + critical_fraction * half, mid - critical_fraction * half
    result: FloatArray = gain * np.where(q > high, high - q, np.where(q < low, low - q, 0.0))
    return result
