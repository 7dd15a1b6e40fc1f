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
_POSITION_SQ: Final = GOAL_POSITION_TOLERANCE * GOAL_POSITION_TOLERANCE
_ORIENTATION_SQ: Final = GOAL_ORIENTATION_TOLERANCE * GOAL_ORIENTATION_TOLERANCE
#: Time after the path's end allowed for reaching the goal tolerance [s].
SETTLE_TIME: Final = 0.5


def outcome(
    time: Any, duration: Any, deviation: FloatArray, limit_joint: Any, bound_stop: Any, collision: Any
) -> tuple[Any, Any, Any]:
    """``(terminated, succeeded, failed)`` after a step that ended at ``time`` [s] of a path lasting ``duration``
    [s], with the task-frame ``deviation`` [m, rad] (6,) or (n, 6), ``limit_joint`` the 1-based joint at its limit
    or -1; bools for one env, arrays (n,) for n. Success: at the goal pose (within the goal tolerances) once
    the path has ended. Failure: a joint limit, a bound stop, a collision, or the goal missed :data:`SETTLE_TIME`
    after the path's end.

    The norms are compared squared, in the same float operations for one env (Python floats: this runs in every
    step of the single env, where numpy scalars cost microseconds per operation) and for many (arrays), so that
    both decide alike to the last bit.
    """
    if deviation.ndim == 1:
        d0, d1, d2, d3, d4, d5 = deviation.tolist()
        at_goal = (
            time >= duration - 1e-9
            and d0 * d0 + d1 * d1 + d2 * d2 <= _POSITION_SQ
            and d3 * d3 + d4 * d4 + d5 * d5 <= _ORIENTATION_SQ
        )
        failed = (
            limit_joint >= 0 or bool(bound_stop) or bool(collision) or (not at_goal and time >= duration + SETTLE_TIME)
        )
        return at_goal or failed, at_goal and not failed, failed
    d = deviation.T
    at_goal = (
        (time >= duration - 1e-9)
        & (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= _POSITION_SQ)
        & (d[3] * d[3] + d[4] * d[4] + d[5] * d[5] <= _ORIENTATION_SQ)
    )
    failed = (limit_joint >= 0) | bound_stop | collision | (~at_goal & (time >= duration + SETTLE_TIME))
    return at_goal | failed, at_goal & ~failed, failed


def _select(condition: Any, a: float, b: Any) -> Any:
    """``np.where(condition, a, b)`` for arrays, ``a if condition else b`` for one env (a tenth of the time)."""
    return np.where(condition, a, b) if isinstance(condition, np.ndarray) else (a if condition else b)


def reward_terms(
    weights: RewardWeights,
    agent_dt: float,
    joint_margin: Any,
    bound_usage: Any,
    action: FloatArray,
    succeeded: Any,
    failed: Any,
) -> dict[str, Any]:
    """The default reward's terms (:class:`~bfr_gym.envs.reward.RewardWeights`) for clipped actions (7,) or
    (n, 7): the reward is their sum in this order. Scalars for one env, arrays (n,) for n."""
    return {
        "reward_completion": _select(succeeded, weights.success, _select(failed, weights.failure, 0.0)),
        "reward_margin": agent_dt * weights.margin * joint_margin,
        "reward_deviation": -agent_dt * weights.deviation * bound_usage,
        "reward_action": -agent_dt * weights.action * _mean_square(action),
    }


def _mean_square(action: FloatArray) -> Any:
    """Mean of the squared entries of (7,) or of each row of (n, 7): for one env in Python floats, summed in
    numpy's order for so few entries (one after the other from 0), so both give the same bits."""
    if action.ndim == 1:
        total = 0.0
        for value in action.tolist():
            total += value * value
        return total / action.shape[0]
    return (action * action).sum(axis=-1) / action.shape[-1]
