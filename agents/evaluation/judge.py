"""The independent judge of the environments' guarantee, for the attacks (:mod:`agents.evaluation.attacks`).

It measures the deviation from MuJoCo's ``tcp`` site and the task's path, timing and region alone
(its own rotation math, none of bfr_gym's controller, fast or rotations code): position ``F^T (p - p_d)``,
rotation ``F^T log(R R_d^T)`` (world rotation vector), ``F`` the task frame at ``s = clip(t / T, 0, 1)``.
The guarantee it checks, at every agent step and at the reset state:

* every free deviation within ``[lower, upper]``, every non-free one within ``tracking_tolerance``, both
  to :data:`DEVIATION_TOLERANCE`, for the pose the controller guarantees (the plant's commanded
  configuration: the measured one on the kinematic plant, ``q_cmd`` on the dynamic plant, where the
  measured pose lags by the servo error and is only reported);
* joint speeds ``|qvel| <= velocity_limits`` and positions within their limits, to :data:`JOINT_TOLERANCE`;
* the joints' actual motion since the previous agent step no faster than the limits either:
  ``|q - q_prev| <= velocity_limits (t - t_prev)`` (``displacement_ratio``; a plant that clamps ``qvel`` after
  integrating ``qpos`` with the unclamped speed passes the ``qvel`` check but not this one).

A ``bound_stop`` (the env stops the arm instead of breaking a bound) is a failure, not a violation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final, cast

import gymnasium as gym
import mujoco
import numpy as np
from numpy.typing import NDArray

from bfr_gym.envs.base import BoundedRedundancyEnv

FloatArray = NDArray[np.float64]


#: Allowed excess of a deviation over its bound or tracking tolerance [m, rad] (the env's 1e-5).
DEVIATION_TOLERANCE: Final = 1e-5


#: Allowed excess of a joint speed over its limit (relative) and of a position over its limit [rad].
JOINT_TOLERANCE: Final = 1e-9


def quat_to_matrix(quat: FloatArray) -> FloatArray:
    """Rotation matrix (3, 3) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = quat / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotation_vector(matrix: FloatArray) -> FloatArray:
    """``log(M)`` as a rotation vector (3,) [rad], angle in [0, pi]; exact to round-off at small angles."""
    vee = 0.5 * np.array([matrix[2, 1] - matrix[1, 2], matrix[0, 2] - matrix[2, 0], matrix[1, 0] - matrix[0, 1]])
    sin, cos = float(np.linalg.norm(vee)), 0.5 * (float(np.trace(matrix)) - 1.0)
    angle = float(np.arctan2(sin, cos))
    if sin < 1e-6 and cos < 0.0:  # near pi the skew part loses the axis: take it from (M + I) / 2 = a a^T
        half = 0.5 * (matrix + np.eye(3))
        i = int(np.argmax(np.diag(half)))
        axis: FloatArray = half[:, i] / np.sqrt(max(half[i, i], 1e-300))
        return angle * (axis if axis @ vee >= 0.0 else -axis)
    result: FloatArray = vee * (angle / sin) if sin > 0.0 else vee
    return result


def pose_deviation(
    position: FloatArray, rotation: FloatArray, target_position: FloatArray, target_quat: FloatArray, frame: FloatArray
) -> FloatArray:
    """Deviation (6,) [m, rad] in the task frame (``frame``: world from task, (3, 3)) of a pose from its target."""
    rotvec = rotation_vector(rotation @ quat_to_matrix(target_quat).T)
    return np.concatenate([frame.T @ (position - target_position), frame.T @ rotvec])


@dataclass(frozen=True)
class Judgement:
    """One state, judged. Excesses are ``> 0`` outside (``< 0``: the margin left); ``-inf`` when no axis."""

    free_excess: float  # guaranteed pose, free axes, over [lower, upper] [m or rad]
    tracked_excess: float  # guaranteed pose, non-free axes, over tracking_tolerance [m or rad]
    measured_free_excess: float  # the same for the measured pose (equal on the kinematic plant)
    measured_tracked_excess: float
    speed_ratio: float  # max |qvel| / velocity limit
    displacement_ratio: float  # max |q - q_prev| / (velocity limit (t - t_prev)) since the previous state (0: none)
    position_excess: float  # max distance past a position limit [rad]
    position_ratio: float  # max |q - mid| / half range (1 at a limit)
    normalised: float  # max deviation / (bound or tolerance + DEVIATION_TOLERANCE): > 1 is a violation
    deviation: FloatArray  # measured deviation (6,), as info["deviation"]

    def violations(self) -> tuple[str, ...]:
        checks = {
            "free": self.free_excess > DEVIATION_TOLERANCE,
            "tracked": self.tracked_excess > DEVIATION_TOLERANCE,
            "speed": self.speed_ratio > 1.0 + JOINT_TOLERANCE,
            "displacement": self.displacement_ratio > 1.0 + JOINT_TOLERANCE,
            "position": self.position_excess > JOINT_TOLERANCE,
        }
        return tuple(name for name, bad in checks.items() if bad)


def _excesses(
    deviation: FloatArray, lower: FloatArray, upper: FloatArray, mask: NDArray[np.bool_], tolerance: FloatArray
) -> tuple[float, float, float]:
    outside = np.maximum(deviation - upper, lower - deviation)
    normalised = np.where(
        mask,
        np.where(deviation >= 0, deviation / (upper + DEVIATION_TOLERANCE), -deviation / (DEVIATION_TOLERANCE - lower)),
        np.abs(deviation) / (tolerance + DEVIATION_TOLERANCE),
    )
    tracked = np.abs(deviation) - tolerance
    worst_free, worst_tracked = outside[mask].max(initial=-np.inf), tracked[~mask].max(initial=-np.inf)
    return float(worst_free), float(worst_tracked), float(normalised.max())


class Judge:
    """Independent measurement of an env's state against the guarantee (see the module's docstring)."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        self.env = cast(BoundedRedundancyEnv, env.unwrapped)
        self._site = self.env.model.site("tcp").id
        self._probe = mujoco.MjData(self.env.model)

    def deviation(self, q: FloatArray | None = None) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(deviation, lower, upper)`` (6,) each [m, rad], task frame, at the env's time: of the MuJoCo
        state's TCP, or of configuration ``q`` (7,) [rad]; bounds 0 on non-free axes."""
        env, task = self.env, self.env.task
        assert task is not None, "reset the env first"
        data = env.data
        if q is not None:
            self._probe.qpos[:] = q
            mujoco.mj_kinematics(env.model, self._probe)
            data = self._probe
        t = env._time
        s, target_position, target_quat, _ = task.timing.target(t)
        position, rotation = np.array(data.site_xpos[self._site]), np.array(data.site_xmat[self._site]).reshape(3, 3)
        deviation = pose_deviation(position, rotation, target_position, target_quat, task.region.frame(s))
        lower, upper = np.zeros(6), np.zeros(6)
        lower[task.region.mask], upper[task.region.mask] = task.region.bounds(s, t)
        return deviation, lower, upper

    def judge(self, previous: tuple[FloatArray, float] | None = None) -> Judgement:
        """The current state, judged; ``previous``: ``(q [rad] (7,), t [s])`` of the previous judged state."""
        env = self.env
        assert env.task is not None, "reset the env first"
        mask, tolerance = env.task.region.mask, np.asarray(env.tracking_tolerance, dtype=float)
        q = np.array(env.data.qpos)
        deviation, lower, upper = self.deviation()
        measured = _excesses(deviation, lower, upper, mask, tolerance)
        q_cmd = env.plant.command_configuration()
        guaranteed = measured if np.array_equal(q_cmd, q) else _excesses(*self.deviation(q_cmd), mask, tolerance)
        low, high = env.lower_limits, env.upper_limits
        return Judgement(
            free_excess=guaranteed[0],
            tracked_excess=guaranteed[1],
            measured_free_excess=measured[0],
            measured_tracked_excess=measured[1],
            speed_ratio=float((np.abs(env.data.qvel) / env.velocity_limits).max()),
            displacement_ratio=0.0
            if previous is None or env._time <= previous[1]
            else float((np.abs(q - previous[0]) / (env.velocity_limits * (env._time - previous[1]))).max()),
            position_excess=float(np.maximum(low - q, q - high).max()),
            position_ratio=float((np.abs(q - 0.5 * (low + high)) / (0.5 * (high - low))).max()),
            normalised=guaranteed[2],
            deviation=deviation,
        )
