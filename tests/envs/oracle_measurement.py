"""Test oracle: the env's measurement (:func:`bfr_gym.envs.measurement.measure`) in numpy, from MuJoCo's site
pose and the controller's (compiled or reference) deviation. Not part of the library."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from bfr_gym.envs import observation
from bfr_gym.envs.base import BoundedRedundancyEnv


def info(env: BoundedRedundancyEnv, cost: float, collision: bool) -> dict[str, Any]:
    """The info values of the env's current state."""
    assert env.controller is not None and env.task is not None
    q = np.array(env.data.qpos)
    deviation, lower, upper = env.controller.deviation(q, env._time)
    free = env.task.region.mask
    usage = np.abs(observation.normalised_deviation(deviation, lower, upper, free))[free]
    s, target_pos, target_quat, _ = env.task.timing.target(env._time)
    site = env.model.site("tcp").id
    ee_quat = np.zeros(4)
    mujoco.mju_mat2Quat(ee_quat, env.data.site_xmat[site])
    tracking = np.where(free, 0.0, np.abs(deviation))
    return {
        "deviation": deviation,
        "bound_lower": lower,
        "bound_upper": upper,
        "tracking_error": np.array([tracking[:3].max(), tracking[3:].max()]),
        "bound_usage": float(usage.max(initial=0.0)),
        "joint_margin": float(observation.joint_margins(q, env.lower_limits, env.upper_limits).min()),
        "cost": float(cost),
        "collision": bool(collision),
        "progress": float(s),
        "ee_pos": np.array(env.data.site_xpos[site]),
        "ee_quat": ee_quat if ee_quat[0] >= 0 else -ee_quat,
        "target_pos": np.array(target_pos),
        "target_quat": np.array(target_quat),
        "time": env._time,
    }


def observation_of(env: BoundedRedundancyEnv, values: dict[str, Any]) -> NDArray[np.float32]:
    """The observation of the env's current state, from its :func:`info` ``values``."""
    assert env.task is not None
    q, qdot = np.array(env.data.qpos), np.array(env.data.qvel)
    region, timing = env.task.region, env.task.timing
    free = region.mask
    lower, upper = values["bound_lower"], values["bound_upper"]
    s = values["progress"]
    ahead = env._time + 1.0
    later_lower, later_upper = np.zeros(6), np.zeros(6)
    later_lower[free], later_upper[free] = region.bounds(timing.progress(ahead), ahead)
    remaining = timing.path.position(1.0) - timing.path.position(s)
    distance = float(np.linalg.norm(remaining))
    direction = region.frame(s).T @ (remaining / distance) if distance > 1e-9 else np.zeros(3)
    return observation.build(
        {
            "joint_position": q / env.upper_limits,
            "joint_velocity": qdot / env.velocity_limits,
            "joint_margin": observation.joint_margins(q, env.lower_limits, env.upper_limits),
            "progress": np.array([s]),
            "deviation": observation.normalised_deviation(values["deviation"], lower, upper, free),
            "bound_lower": lower,
            "bound_upper": upper,
            "bound_rate": (later_upper - later_lower) - (upper - lower),
            "free_axes": free.astype(float),
            "path_direction": direction,
            "tcp_position": values["ee_pos"] / observation.WORKSPACE_SCALE,
            "target_quaternion": values["target_quat"],
        }
    )
