"""Hand-coded policies with stable-baselines3's ``predict`` signature, so evaluations treat them like
learned ones: the eq. (13) joint-limit avoidance of the paper, and the zero null-space velocity."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from bfr_gym.control.equations import joint_limit_avoidance
from bfr_gym.envs.observation import joint_positions
from bfr_gym.robot.catalog import load_robot

FloatArray = NDArray[np.float64]
Observation = NDArray[np.float32]


class ZeroPolicy:
    """``qdot_n = 0``: plain eq. (5) tracking, no use of the null space."""

    def predict(
        self,
        observation: Observation,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Observation, Any]:
        batch = np.asarray(observation).shape[:-1]
        return np.zeros((*batch, 7), dtype=np.float32), state


class JointLimitAvoidancePolicy:
    """Eq. (13) from the observation: ``qdot_n,i = K_n (a q_lim,i - q_i)`` outside ``a`` of the range.

    Args:
        null_space_speed: The env's ``qdot_n`` per unit action [rad/s], scalar or (7,); default the
            joint velocity limits (the envs' default).
        critical_fraction: ``a`` (paper: 0.9).
        gain: ``K_n`` [1/s].
        limits: The robot's ``(lower, upper)`` position limits [rad], each (7,); default the default robot's.
            :meth:`for_env` takes them and ``null_space_speed`` from the env.
    """

    def __init__(
        self,
        null_space_speed: float | FloatArray | None = None,
        critical_fraction: float = 0.9,
        gain: float = 10.0,
        limits: tuple[FloatArray, FloatArray] | None = None,
    ) -> None:
        default = load_robot()
        self.lower, self.upper = (default.lower, default.upper) if limits is None else limits
        speed = default.velocity_limits if null_space_speed is None else null_space_speed
        self.null_space_speed = np.broadcast_to(np.asarray(speed, dtype=float), (7,)).copy()
        self.critical_fraction, self.gain = critical_fraction, gain

    @classmethod
    def for_env(cls, env: gym.Env[Any, Any], **kwargs: Any) -> JointLimitAvoidancePolicy:
        """The policy matched to ``env``'s action scaling."""
        base = env.unwrapped
        limits = (base.lower_limits, base.upper_limits)  # type: ignore[attr-defined]
        return cls(null_space_speed=base.null_space_speed, limits=limits, **kwargs)  # type: ignore[attr-defined]

    def predict(
        self,
        observation: Observation,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Observation, Any]:
        q = joint_positions(observation, self.lower, self.upper)
        qdot_n = joint_limit_avoidance(q, self.lower, self.upper, self.critical_fraction, self.gain)
        return np.clip(qdot_n / self.null_space_speed, -1.0, 1.0).astype(np.float32), state
