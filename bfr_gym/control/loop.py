"""The compiled closed loop on the kinematic plant ``q <- q + dt qdot_c``, and the deviation it measures."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from bfr_gym.control.inputs import ERROR, KernelInputs, borrow, row_of
from bfr_gym.control.step import cached_kinematics, step, task_error_into
from bfr_gym.core.jit import borrowed, jit

FloatArray = NDArray[np.float64]


@jit
def _outside(q: FloatArray, row: int, inputs: KernelInputs, tolerance: float) -> bool:
    """Whether a free-direction deviation at ``q`` against the task's ``row`` lies outside its bounds, or a
    non-free one outside its tracking tolerance, by more than ``tolerance`` [m, rad] (borrowed ``inputs``)."""
    work, task, tracking = inputs.work, inputs.task, inputs.gains.tracking_tolerance
    entry = cached_kinematics(q, inputs.robot.chain, work)
    task_error_into(entry, task.position[row], task.quat[row], task.frame_t[row], work)
    e_lo, e_hi = task.error_lower[row], task.error_upper[row]
    for j in range(task.free.shape[0]):
        deviation = -work[ERROR[0] + task.free[j]]
        if deviation > -e_lo[j] + tolerance or deviation < -e_hi[j] - tolerance:
            return True
    for j in range(task.constrained.shape[0]):
        a = task.constrained[j]
        if abs(work[ERROR[0] + a]) > tracking[a] + tolerance:
            return True
    return False


@jit
def deviation_into(
    q: FloatArray, row: int, inputs: KernelInputs, deviation: FloatArray, lower: FloatArray, upper: FloatArray
) -> FloatArray:
    """Deviation from the target of the task's ``row`` at ``q`` and its bounds into ``deviation``, ``lower``,
    ``upper`` (6,) [m, rad], task frame, bounds 0 in non-free directions; returns the cached kinematics entry of
    ``q`` (:func:`~bfr_gym.control.step.cached_kinematics`), a borrowed view of the work array: compiled callers
    only."""
    own = borrow(inputs)
    work, task = own.work, own.task
    entry = cached_kinematics(borrowed(q), own.robot.chain, work)
    task_error_into(entry, task.position[row], task.quat[row], task.frame_t[row], work)
    lower[:], upper[:] = 0.0, 0.0
    for i in range(6):
        deviation[i] = -work[ERROR[0] + i]
    for j in range(task.free.shape[0]):
        lower[task.free[j]], upper[task.free[j]] = -task.error_upper[row, j], -task.error_lower[row, j]
    return entry


@jit
def deviation(q: FloatArray, inputs: KernelInputs) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(deviation, lower, upper)``, (6,) each, against row 0 of the task, as :func:`deviation_into`."""
    result, lower, upper = np.empty(6), np.empty(6), np.empty(6)
    deviation_into(q, 0, inputs, result, lower, upper)
    return result, lower, upper


@jit
def _command_into(
    q: FloatArray, row: int, qdot_n: FloatArray, inputs: KernelInputs, qdot: FloatArray, error: FloatArray,
    tolerance: float,
) -> tuple[float, bool, int, bool]:
    """One control step (:func:`bfr_gym.control.step.step`) into ``qdot`` (7,) [rad/s] and ``error`` (6,), and
    whether it may be executed: ``(self_motion_scale, task_velocity_limited, 1-based joint that it would take to
    its position limit or 0, stop: the step after it would leave a bound or the tracking tolerance by more than
    tolerance)`` (borrowed arrays)."""
    scale, task_limited, predicted = step(q, row, qdot_n, inputs, qdot, error)
    dt, lower, upper = inputs.gains.dt, inputs.robot.lower_limits, inputs.robot.upper_limits
    for i in range(7):
        q_next = q[i] + dt * qdot[i]
        if q_next >= upper[i] or q_next <= lower[i]:
            return scale, task_limited, i + 1, False
    return scale, task_limited, 0, predicted > tolerance


@jit
def command(
    q: FloatArray, control_step: int, qdot_n: FloatArray, tolerance: float, inputs: KernelInputs
) -> tuple[FloatArray, float, bool, int, bool]:
    """:func:`advance_kinematic`'s control step for a plant that integrates the command itself (the dynamic one):
    at configuration ``q`` [rad] (7,) and ``control_step`` (in ``inputs``' window), ``(qdot_c [rad/s] (7,),
    self_motion_scale, task_velocity_limited, 1-based joint at its limit or 0, stop)``."""
    qdot, error = np.empty(7), np.empty(6)
    task = inputs.task
    scale, limited, joint, stop = _command_into(
        borrowed(q), row_of(task.first, task.progress.shape[0], control_step), borrowed(qdot_n), borrow(inputs),
        qdot, error, tolerance,
    )  # fmt: skip
    return qdot, scale, limited, joint, stop


@jit
def outside(q: FloatArray, control_step: int, tolerance: float, inputs: KernelInputs) -> bool:
    """Whether the pose at ``q`` [rad] (7,) leaves a bound or the tracking tolerance by more than ``tolerance`` at
    ``control_step`` (in ``inputs``' window), as :func:`advance_kinematic` checks after each step."""
    task = inputs.task
    return _outside(borrowed(q), row_of(task.first, task.progress.shape[0], control_step), borrow(inputs), tolerance)


@jit
def advance_kinematic(
    q: FloatArray, first_step: int, qdot_n: FloatArray, steps: int, tolerance: float, inputs: KernelInputs
) -> tuple[FloatArray, FloatArray, int, int, bool, bool, float, bool]:
    """Up to ``steps`` control periods from control step ``first_step`` on the kinematic plant with ``qdot_n``
    held; ``inputs``' task must hold the rows of steps ``first_step`` to ``first_step + steps``.

    Returns ``(q, last qdot_c, steps done, 1-based joint at its limit or 0, bound or tracking tolerance
    exceeded by more than tolerance, stopped because the next step would leave them by more than tolerance,
    sum of self-motion scales, task velocity limited)``; stops before a step that would take a joint to its
    limit or a deviation out of its bounds or tracking tolerance, as the env's stepwise loop does.
    """
    dt = inputs.gains.dt
    q = q.copy()
    qdot, qdot_c, error = np.empty(7), np.zeros(7), np.empty(6)
    exceeded, limited, scale_sum = False, False, 0.0
    own = borrow(inputs)
    q_b, qdot_n_b = borrowed(q), borrowed(qdot_n)  # q: this function's own copy, returned at the end
    first, rows = own.task.first, own.task.progress.shape[0]
    for k in range(first_step, first_step + steps):
        row = row_of(first, rows, k)
        scale, task_limited, joint, stop = _command_into(q_b, row, qdot_n_b, own, qdot, error, tolerance)
        scale_sum += scale
        limited |= task_limited
        if joint != 0 or stop:
            return q, qdot_c, k - first_step, joint, exceeded, stop, scale_sum, limited
        for i in range(7):
            q[i] = q[i] + dt * qdot[i]
        qdot_c[:] = qdot
        exceeded |= _outside(q_b, row_of(first, rows, k + 1), own, tolerance)
    return q, qdot_c, steps, 0, exceeded, False, scale_sum, limited
