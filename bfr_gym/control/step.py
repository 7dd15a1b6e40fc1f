"""One control step, compiled: eqs. (5)-(12) with the safety extensions, tied to a robot, a task and gains.

Per step: eq. (7) error, rotated into the task frame; eq. (12) dead-zone edges, tightened by the bounds' inward
rate; eq. (8) dead-zone; eq. (9) self-motion; eq. (11) saturation; eq. (10) task command, clamped so that the
linearised next error stays in the next bounds; eq. (5) joint command; then a check of the exact next pose that
scales ``qdot_n`` back when needed (:mod:`bfr_gym.control.safety`). Kernels work on borrowed inputs
(:func:`bfr_gym.control.inputs.borrow`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from bfr_gym.control import equations as eq
from bfr_gym.control import safety
from bfr_gym.control.inputs import (
    CACHE,
    CACHE_SLOTS,
    CACHE_STATE,
    CANDIDATE,
    CORRECTION,
    ERROR,
    ERROR_HAT,
    EXCESS,
    HIGHEST,
    JAC,
    LOWEST,
    NULL,
    PINV,
    PINV_A,
    Q_NEXT,
    QUAT,
    ROWS,
    SATURATED,
    SLOT_SIZE,
    TASK_V,
    TEMP6,
    TEMP7,
    V_D,
    WORLD_ERROR,
    XBAR,
    KernelInputs,
    borrow,
)
from bfr_gym.control.safety import CHECK_SLACK, NEWTON_CORRECTIONS, SCALE_BISECTION_STEPS
from bfr_gym.core.jit import borrowed, jit
from bfr_gym.core.linalg import SINGULAR_VALUE_THRESHOLD, damped_pinv_into, factor, matvec, project_out
from bfr_gym.core.rotations import quat_into
from bfr_gym.robot.chain import chain_into

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@jit
def cached_kinematics(q: FloatArray, chain: FloatArray, work: FloatArray) -> FloatArray:
    """Forward kinematics at ``q`` from the cache, or computed into its least recently used slot: the
    slot's flat view ``[q (7), p (3), R (9), joint positions (21), joint axes (21)]``."""
    cache = work[CACHE[0] : CACHE[1]]
    state = work[CACHE_STATE[0] : CACHE_STATE[1]]
    for slot in range(CACHE_SLOTS):
        if state[slot] != 0.0:
            entry = cache[slot * SLOT_SIZE : (slot + 1) * SLOT_SIZE]
            same = True
            for i in range(7):
                if entry[i] != q[i]:
                    same = False
                    break
            if same:
                state[2] = slot
                return entry
    slot = 1 - int(state[2])
    entry = cache[slot * SLOT_SIZE : (slot + 1) * SLOT_SIZE]
    entry[:7] = q
    chain_into(q, chain, entry[7:])
    state[slot], state[2] = 1.0, slot
    return entry


@jit
def task_error_into(
    entry: FloatArray, position: FloatArray, quat_d: FloatArray, frame_t: FloatArray, work: FloatArray
) -> None:
    """Eq. (7) error in the task frame ``frame_t`` (task from world, (3, 3)) at the cached pose ``entry`` against
    the target ``(position (3,), quat_d (4,))`` into ``error`` (6,) of ``work``."""
    quat = work[QUAT[0] : QUAT[1]]
    quat_into(entry[10:19], quat)
    world = work[WORLD_ERROR[0] : WORLD_ERROR[1]]
    eq.pose_error_into(position, quat_d, entry[7:10], quat, world)
    error = work[ERROR[0] : ERROR[1]]
    for block in (0, 3):
        for i in range(3):
            acc = 0.0
            for c in range(3):
                acc += frame_t[i, c] * world[block + c]
            error[block + i] = acc


@jit
def _command(
    scale: float,
    pullback: float,
    correct: bool,
    kp: FloatArray,
    free: IntArray,
    constrained: IntArray,
    work: FloatArray,
    implicit: bool,
    qdot_c: FloatArray,
) -> None:
    """Eqs. (10) and (5): ``qdot_c = J^# xdot_c + scale (I - J^# J) qdot_n`` with the free rows of
    ``xdot_c = v_d + K_p (pullback * e_hat) + scale * saturated`` clamped to the step-ahead limits, plus
    ``correction`` when ``correct``."""
    v_d, error_hat = work[V_D[0] : V_D[1]], work[ERROR_HAT[0] : ERROR_HAT[1]]
    saturated, task_velocity = work[SATURATED[0] : SATURATED[1]], work[TASK_V[0] : TASK_V[1]]
    lowest, highest = work[LOWEST[0] : LOWEST[1]], work[HIGHEST[0] : HIGHEST[1]]
    correction, null_projected = work[CORRECTION[0] : CORRECTION[1]], work[NULL[0] : NULL[1]]
    for r in range(6):
        task_velocity[r] = eq.combined_task_velocity(v_d[r], kp[r], error_hat[r], scale * saturated[r])
    for j in range(free.shape[0]):
        a = free[j]
        value = eq.combined_task_velocity(v_d[a], kp[a], error_hat[a] * pullback, scale * saturated[a])
        value = min(max(value, lowest[j]), highest[j])
        task_velocity[a] = value + correction[j] if correct else value + 0.0
    pinv = work[PINV[0] : PINV[1]].reshape((7, 6))
    eq.joint_velocity_into(task_velocity, null_projected, scale, pinv, implicit, constrained, free, work, qdot_c)


@jit
def _within_speed(qdot: FloatArray, velocity_limits: FloatArray) -> bool:
    for i in range(qdot.shape[0]):  # noqa: SIM110 (a loop: numba compiles no generator inside all())
        if abs(qdot[i]) > velocity_limits[i]:
            return False
    return True


@jit
def _excess(
    q: FloatArray,
    qdot: FloatArray,
    dt: float,
    chain: FloatArray,
    target: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    free: IntArray,
    constrained: IntArray,
    tracking_tolerance: FloatArray,
    work: FloatArray,
) -> float:
    """Signed amount by which the exact next error leaves its bounds into ``excess`` (k,); returns the largest
    magnitude of that and of the amount by which a non-free axis leaves its tracking tolerance [m, rad].
    ``target``: the next step's position, quaternion, task frame and error bounds. Overwrites ``error``."""
    position, quat, frame_t, e_lo_next, e_hi_next = target
    candidate = work[CANDIDATE[0] : CANDIDATE[1]]
    for i in range(7):
        candidate[i] = q[i] + dt * qdot[i]
    task_error_into(cached_kinematics(candidate, chain, work), position, quat, frame_t, work)
    error, excess = work[ERROR[0] : ERROR[1]], work[EXCESS[0] : EXCESS[1]]
    largest = 0.0
    for j in range(free.shape[0]):
        nxt = error[free[j]]
        excess[j] = nxt - min(max(nxt, e_lo_next[j]), e_hi_next[j])
        largest = max(largest, abs(excess[j]))
    for j in range(constrained.shape[0]):
        a = constrained[j]
        largest = max(largest, abs(error[a]) - tracking_tolerance[a])
    return largest


@jit
def step(
    q: FloatArray, row: int, qdot_n: FloatArray, inputs: KernelInputs, qdot_c: FloatArray, error_out: FloatArray
) -> tuple[float, bool, float]:
    """One control step against the target of ``row`` of the borrowed ``inputs``' task (the next row is one
    period later) into ``qdot_c`` (7,) and ``error_out`` (6,): returns ``(self_motion_scale,
    task_velocity_limited, predicted_violation)``."""
    work, task, gains, chain = inputs.work, inputs.task, inputs.gains, inputs.robot.chain
    velocity_limits, free, constrained = inputs.robot.velocity_limits, task.free, task.constrained
    kp, xbar_cap, dt, tracking = gains.kp, gains.self_motion_limit, gains.dt, gains.tracking_tolerance
    k, m = free.shape[0], constrained.shape[0]
    next_row = min(row + 1, task.progress.shape[0] - 1)

    entry = cached_kinematics(q, chain, work)
    task_error_into(entry, task.position[row], task.quat[row], task.frame_t[row], work)
    error = work[ERROR[0] : ERROR[1]]
    error_out[:] = error
    v_d, frame_t, velocity = work[V_D[0] : V_D[1]], task.frame_t[row], task.velocity[row]
    for block in (0, 3):  # desired velocity in the task frame
        for i in range(3):
            acc = 0.0
            for c in range(3):
                acc += frame_t[i, c] * velocity[block + c]
            v_d[block + i] = acc

    # Geometric Jacobian (world axes) rotated into the task frame, (6, 7).
    jac = work[JAC[0] : JAC[1]].reshape((6, 7))
    p, joint_positions, joint_axes = entry[7:10], entry[19:40].reshape((7, 3)), entry[40:61].reshape((7, 3))
    for i in range(7):
        wx, wy, wz = joint_axes[i, 0], joint_axes[i, 1], joint_axes[i, 2]
        rx, ry, rz = p[0] - joint_positions[i, 0], p[1] - joint_positions[i, 1], p[2] - joint_positions[i, 2]
        lin0, lin1, lin2 = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
        for r in range(3):
            jac[r, i] = 0.0 + frame_t[r, 0] * lin0 + frame_t[r, 1] * lin1 + frame_t[r, 2] * lin2
            jac[3 + r, i] = 0.0 + frame_t[r, 0] * wx + frame_t[r, 1] * wy + frame_t[r, 2] * wz

    e_lo, e_hi = task.error_lower[row], task.error_upper[row]
    e_lo_next, e_hi_next = task.error_lower[next_row], task.error_upper[next_row]
    target = (task.position[next_row], task.quat[next_row], task.frame_t[next_row], e_lo_next, e_hi_next)

    # Eq. (12) with the bounds' inward motion taken off and the saturation shrunk to fit (safety.py); eq. (8);
    # the step-ahead limits of the free directions' command.
    xbar, error_hat = work[XBAR[0] : XBAR[1]], work[ERROR_HAT[0] : ERROR_HAT[1]]
    lowest, highest = work[LOWEST[0] : LOWEST[1]], work[HIGHEST[0] : HIGHEST[1]]
    error_hat[:] = error
    for j in range(k):
        a = free[j]
        kp_a, e = kp[a], error[a]
        rate_lo, rate_hi = safety.inward_rates(e_lo[j], e_hi[j], e_lo_next[j], e_hi_next[j], dt)
        xbar[j] = safety.self_motion_limit(e_lo[j], e_hi[j], xbar_cap[a], kp_a, rate_lo, rate_hi)
        lower_edge, upper_edge = eq.dead_zone_edges(
            e_lo[j] + rate_lo / kp_a, e_hi[j] - rate_hi / kp_a, -xbar[j], xbar[j], kp_a
        )
        lower_edge, upper_edge = safety.collapse_inverted(lower_edge, upper_edge)
        error_hat[a] = eq.dead_zone(e, lower_edge, upper_edge)
        lowest[j], highest[j] = safety.step_ahead_limits(e, v_d[a], e_lo_next[j], e_hi_next[j], dt)

    # Eq. (9) self-motion in the free directions, saturated by eq. (11); the projectors of eqs. (9) and (5)
    # from one factorisation of the rows in the order [constrained, free] (bfr_gym.core.linalg.factor).
    rows = work[ROWS[0] : ROWS[1]].reshape((6, 7))
    for r in range(m):
        rows[r, :] = jac[constrained[r]]
    for j in range(k):
        rows[m + j, :] = jac[free[j]]
    bound_all, bound_constrained = factor(rows, m, work)
    implicit = bound_all >= SINGULAR_VALUE_THRESHOLD  # no damping: apply J^+ from the factorisation
    temp6, temp7 = work[TEMP6[0] : TEMP6[1]], work[TEMP7[0] : TEMP7[1]]
    temp7[:] = qdot_n
    if bound_constrained >= SINGULAR_VALUE_THRESHOLD:
        project_out(temp7, m, work)
    else:  # J_A near a singularity: the explicit damped pseudo-inverse
        jac_a = rows[:m]  # the constrained rows, still intact (factor worked on a copy)
        pinv_a = work[PINV_A[0] : PINV_A[0] + 7 * m].reshape((7, m))
        damped_pinv_into(jac_a, pinv_a, work)
        matvec(jac_a, qdot_n, temp6[:m])
        matvec(pinv_a, temp6[:m], temp7)
        for i in range(7):
            temp7[i] = qdot_n[i] - temp7[i]
    saturated = work[SATURATED[0] : SATURATED[1]]
    saturated[:] = 0.0
    for j in range(k):
        a = free[j]
        saturated[a] = eq.saturate(eq.free_self_motion(jac[a], temp7), xbar[j], -xbar[j])

    null_projected = work[NULL[0] : NULL[1]]
    null_projected[:] = qdot_n
    if implicit:
        project_out(null_projected, 6, work)
    else:
        pinv = work[PINV[0] : PINV[1]].reshape((7, 6))
        damped_pinv_into(jac, pinv, work)
        matvec(jac, qdot_n, temp6)
        matvec(pinv, temp6, temp7)
        for i in range(7):
            null_projected[i] = qdot_n[i] - temp7[i]

    excess, correction = work[EXCESS[0] : EXCESS[1]], work[CORRECTION[0] : CORRECTION[1]]

    def excess_of(qdot: FloatArray) -> float:
        return _excess(q, qdot, dt, chain, target, free, constrained, tracking, work)

    def feasible(qdot: FloatArray) -> bool:
        return _within_speed(qdot, velocity_limits) and excess_of(qdot) <= CHECK_SLACK

    def largest(vary_pullback: bool) -> float:
        """Largest self-motion scale (or, without self-motion, pull-back) in [0, 1], to 2^-10, whose command
        is feasible (it is at 0); leaves that command in ``qdot_c``."""
        low, high = 0.0, 1.0
        for _ in range(SCALE_BISECTION_STEPS):
            mid = 0.5 * (low + high)
            scale_, pullback = (0.0, mid) if vary_pullback else (mid, 1.0)
            _command(scale_, pullback, False, kp, free, constrained, work, implicit, qdot_c)
            if feasible(qdot_c):
                low = mid
            else:
                high = mid
        scale_, pullback = (0.0, low) if vary_pullback else (low, 1.0)
        _command(scale_, pullback, False, kp, free, constrained, work, implicit, qdot_c)
        return low

    scale, task_limited = 1.0, False
    _command(1.0, 1.0, False, kp, free, constrained, work, implicit, qdot_c)
    if not feasible(qdot_c):
        scale = 0.0
        _command(0.0, 1.0, False, kp, free, constrained, work, implicit, qdot_c)
        newton_pullback = 1.0
        if not _within_speed(qdot_c, velocity_limits):  # give up the free directions' pull-back first
            task_limited = True
            newton_pullback = 0.0
            _command(0.0, 0.0, False, kp, free, constrained, work, implicit, qdot_c)
            if not _within_speed(qdot_c, velocity_limits):
                newton_pullback = -1.0  # then slow everything
                worst = 0.0
                for i in range(7):
                    worst = max(worst, abs(qdot_c[i]) / velocity_limits[i])
                for i in range(7):
                    qdot_c[i] = qdot_c[i] / worst
            elif feasible(qdot_c):
                newton_pullback = -1.0
                largest(True)
        elif feasible(qdot_c):
            newton_pullback = -1.0
            scale = largest(False)
        if newton_pullback >= 0.0:  # curvature: Newton-correct the linearised step-ahead clamp
            correction[:] = 0.0
            candidate = work[Q_NEXT[0] : Q_NEXT[1]]
            for _ in range(NEWTON_CORRECTIONS):
                excess_of(qdot_c)
                for j in range(k):
                    correction[j] = correction[j] + excess[j] / dt
                _command(0.0, newton_pullback, True, kp, free, constrained, work, implicit, candidate)
                if not _within_speed(candidate, velocity_limits):
                    break
                qdot_c[:] = candidate
                if feasible(qdot_c):
                    break
    predicted = 0.0
    if scale != 1.0:
        predicted = excess_of(qdot_c)
    return scale, task_limited, predicted


@jit
def compute(
    q: FloatArray, qdot_n: FloatArray, inputs: KernelInputs
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, float, bool, float, NDArray[np.bool_]]:
    """A ``ControlStep``'s fields but the progress against row 0 of ``inputs``' task: ``(qdot_c, error,
    bound_lower, bound_upper, self_motion_scale, task_velocity_limited, predicted_violation, at_limit)``
    (``at_limit``: (7,) flags)."""
    qdot_c, error = np.empty(7), np.empty(6)
    scale, task_limited, predicted = step(borrowed(q), 0, borrowed(qdot_n), borrow(inputs), qdot_c, error)
    robot, task = inputs.robot, inputs.task
    at_limit = np.empty(7, dtype=np.bool_)
    for i in range(7):
        q_next = q[i] + inputs.gains.dt * qdot_c[i]
        at_limit[i] = q_next >= robot.upper_limits[i] or q_next <= robot.lower_limits[i]
    bound_lower, bound_upper = np.zeros(6), np.zeros(6)
    for j in range(task.free.shape[0]):
        bound_lower[task.free[j]] = -task.error_upper[0, j]
        bound_upper[task.free[j]] = -task.error_lower[0, j]
    return qdot_c, error, bound_lower, bound_upper, scale, task_limited, predicted, at_limit
