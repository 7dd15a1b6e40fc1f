"""Closed-loop runs of the controller on the kinematic plant ``q_{k+1} = q_k + dt qdot_c`` (the paper's)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bfr_gym.control.controller import BoundedRedundancyController
from bfr_gym.validation import finite_array

FloatArray = NDArray[np.float64]
#: ``qdot_n = policy(q, t)``: [rad] (7,), [s] -> [rad/s] (7,).
NullSpacePolicy = Callable[[FloatArray, float], FloatArray]

#: Pose error at the end of the path within which the task counts as completed [m], [rad] (the envs' success).
GOAL_POSITION_TOLERANCE = 1e-3
GOAL_ORIENTATION_TOLERANCE = 1e-2


@dataclass(frozen=True)
class Rollout:
    """A recorded run; arrays have one row per control step, the start included.

    Attributes:
        time: [s], (N,). q: [rad], (N, 7). joint_velocity: command applied from that row [rad/s], (N, 7)
        (last row zero). deviation, bound_lower, bound_upper: task frame [m, rad], (N, 6).
        tcp_position, target_position: world [m], (N, 3).
        completed: the goal was reached within tolerance without an abort.
        aborted_joint: 1-based joint that reached its position limit, or None.
        abort_time: when it did [s], or None.
        max_violation: largest amount by which a free-direction deviation exceeded its bound [m, rad].
        task_velocity_limited_steps: steps where the task part alone hit a joint velocity limit.
        final_position_error, final_orientation_error: pose error of the last row against the goal
            (the path's end) [m], [rad].
    """

    time: FloatArray
    q: FloatArray
    joint_velocity: FloatArray
    deviation: FloatArray
    bound_lower: FloatArray
    bound_upper: FloatArray
    tcp_position: FloatArray
    target_position: FloatArray
    completed: bool
    aborted_joint: int | None
    abort_time: float | None
    max_violation: float
    task_velocity_limited_steps: int
    final_position_error: float
    final_orientation_error: float


def run_kinematic(
    controller: BoundedRedundancyController,
    q0: FloatArray,
    policy: NullSpacePolicy,
    settle_time: float = 0.5,
) -> Rollout:
    """Follow the path from ``q0`` until ``duration + settle_time``, or until a joint reaches its limit.

    The run aborts, as in the paper, at the first step whose command would take a joint to its limit;
    that joint is stopped at the limit.
    """
    q = finite_array("q0", q0, (7,)).copy()
    dt = controller.dt
    steps = round((controller.timing.duration + settle_time) / dt)
    rows: dict[str, list[FloatArray]] = {k: [] for k in ("q", "qdot", "dev", "lo", "hi", "tcp", "target")}
    times: list[float] = []
    aborted_joint: int | None = None
    limited = 0

    def record(q: FloatArray, t: float, qdot: FloatArray) -> None:
        deviation, lower, upper = controller.deviation(q, t)
        times.append(t)
        rows["q"].append(q.copy())
        rows["qdot"].append(qdot)
        rows["dev"].append(deviation)
        rows["lo"].append(lower)
        rows["hi"].append(upper)
        rows["tcp"].append(controller.kinematics.pose_at(q)[0])
        rows["target"].append(controller.timing.target(t)[1])

    for k in range(steps):
        t = k * dt
        step = controller.compute(q, t, policy(q, t))
        limited += step.task_velocity_limited
        if step.limit_reached:
            aborted_joint = step.limit_reached[0] + 1
            stopped = np.clip(q + dt * step.joint_velocity, controller.lower_limits, controller.upper_limits)
            record(q, t, (stopped - q) / dt)
            q = stopped
            record(q, t + dt, np.zeros(7))
            break
        record(q, t, step.joint_velocity)
        q = q + dt * step.joint_velocity
    else:
        record(q, steps * dt, np.zeros(7))

    deviation = np.array(rows["dev"])
    lower, upper = np.array(rows["lo"]), np.array(rows["hi"])
    excess = np.maximum(deviation - upper, lower - deviation)[:, controller.region.mask]
    max_violation = float(max(0.0, excess.max(initial=0.0)))
    # Against the goal pose (the target at s = 1), so an aborted run reports how far it stopped short.
    final = controller.deviation(q, max(times[-1], controller.timing.duration))[0]
    final_position_error = float(np.linalg.norm(final[:3]))
    final_orientation_error = float(np.linalg.norm(final[3:]))
    completed = (
        aborted_joint is None
        and final_position_error <= GOAL_POSITION_TOLERANCE
        and final_orientation_error <= GOAL_ORIENTATION_TOLERANCE
    )
    return Rollout(
        time=np.array(times),
        q=np.array(rows["q"]),
        joint_velocity=np.array(rows["qdot"]),
        deviation=deviation,
        bound_lower=lower,
        bound_upper=upper,
        tcp_position=np.array(rows["tcp"]),
        target_position=np.array(rows["target"]),
        completed=completed,
        aborted_joint=aborted_joint,
        abort_time=times[-1] if aborted_joint is not None else None,
        max_violation=max_violation,
        task_velocity_limited_steps=int(limited),
        final_position_error=final_position_error,
        final_orientation_error=final_orientation_error,
    )
