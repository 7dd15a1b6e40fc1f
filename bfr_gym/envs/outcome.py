"""How an agent step ends and what it is worth, for one env (scalars) or many (arrays, one entry per env).

The single env (:class:`bfr_gym.envs.base.BoundedRedundancyEnv`) and the native vector env
(:mod:`bfr_gym.envs.vector`) both call these, so that a sub-env of the vector env terminates and is rewarded
exactly as the single env is.
"""

from __future__ import annotations

from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from bfr_gym.control.rollout import GOAL_ORIENTATION_TOLERANCE, GOAL_POSITION_TOLERANCE
from bfr_gym.envs.reward import RewardWeights

FloatArray = NDArray[np.float64]
#: Time after the path's end allowed for reaching the goal tolerance [s].
SETTLE_TIME: Final = 0.5


def outcome(
    time: Any, duration: Any, deviation: FloatArray, limit_joint: Any, bound_stop: Any, collision: Any
) -> tuple[Any, Any, Any]:
    """``(terminated, succeeded, failed)`` after a step that ended at ``time`` [s] of a path lasting ``duration``
    [s], with the task-frame ``deviation`` [m, rad] (..., 6), ``limit_joint`` the 1-based joint at its limit or
    -1; scalars for one env, arrays (n,) for n. Success: at the goal pose (within the goal tolerances) once the
    path has ended. Failure: a joint limit, a bound stop, a collision, or the goal missed
    :data:`SETTLE_TIME` after the path's end."""
    position_error = np.sqrt(np.sum(deviation[..., :3] * deviation[..., :3], axis=-1))
    orientation_error = np.sqrt(np.sum(deviation[..., 3:] * deviation[..., 3:], axis=-1))
    at_goal = (
        (time >= duration - 1e-9)
        & (position_error <= GOAL_POSITION_TOLERANCE)
        & (orientation_error <= GOAL_ORIENTATION_TOLERANCE)
    )
    failed = (limit_joint >= 0) | bound_stop | collision | (~at_goal & (time >= duration + SETTLE_TIME))
    return at_goal | failed, at_goal & ~failed, failed


def reward_terms(
    weights: RewardWeights,
    agent_dt: float,
    joint_margin: Any,
    bound_usage: Any,
    action: FloatArray,
    succeeded: Any,
    failed: Any,
) -> dict[str, Any]:
    """The default reward's terms (:class:`~bfr_gym.envs.reward.RewardWeights`) for clipped actions (..., 7):
    the reward is their sum in this order. Scalars in, 0-d arrays out for one env; arrays (n,) for n."""
    return {
        "reward_completion": np.where(succeeded, weights.success, np.where(failed, weights.failure, 0.0)),
        "reward_margin": agent_dt * weights.margin * np.asarray(joint_margin),
        "reward_deviation": -agent_dt * weights.deviation * np.asarray(bound_usage),
        "reward_action": -agent_dt * weights.action * ((action * action).sum(axis=-1) / action.shape[-1]),
    }
