"""A model-based null-space policy that looks ahead along the path: eq. 13 plus anticipation.

Eq. 13 reacts to a joint only once it is beyond ``a`` of its range, and then the self-motion left is often
too slow for what the path still asks (the failures on RandomLine are joints at their limits). This policy
predicts the configurations the rest of the path will take the arm to if it adds no self-motion
(:func:`bfr_gym.robot.ik.follow_poses` at a few times ahead), measures the smallest joint margin among them
(a soft minimum), and moves along the null vector of the Jacobian in the direction that raises it:

    q̇_n = eq13(q) + K_a · (dm/dσ) · n(q),    m = soft-min over predictions and joints of the margin,

where ``n`` is the unit null vector of the 6 x 7 Jacobian and ``dm/dσ`` the central difference of ``m``
when ``q`` is moved by ``±probe`` along ``n``. It reads the task (the path and its timing, which a
controller is given) and the robot model from the env, and the configuration from the observation; it
does not see the simulator's future, unlike :mod:`agents.planner`. Not learned: a hand-designed reference
between eq. 13 and the planner. Its constants were chosen on validation seeds (agents/policies/README.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from agents.baselines import JointLimitAvoidancePolicy
from bfr_gym.envs.base import BoundedRedundancyEnv
from bfr_gym.envs.observation import SLICES, joint_positions
from bfr_gym.robot.chain import compiled_robot, forward_kinematics, tcp_jacobian
from bfr_gym.robot.ik import follow_poses

FloatArray = NDArray[np.float64]
Observation = NDArray[np.float32]


@dataclass(frozen=True)
class LookaheadConfig:
    """Constants of :class:`LookaheadPolicy`.

    Attributes:
        horizons: How far ahead the predictions are [s]; ``inf`` is the path's end.
        gain: ``K_a``: self-motion speed per unit margin gradient [rad/s per (1/rad)].
        temperature: Softness of the minimum over predicted margins (margins are 1 at mid-range, 0 at a limit).
        probe: Step along the null vector for the central difference [rad].
        iterations: Newton steps per predicted pose.
        critical_fraction: Eq. 13's ``a``.
        eq13_gain: Eq. 13's ``K_n`` [1/s].
    """

    horizons: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0, math.inf)
    gain: float = 20.0
    temperature: float = 0.05
    probe: float = 0.02
    iterations: int = 8
    critical_fraction: float = 0.9
    eq13_gain: float = 10.0


@dataclass(frozen=True)
class Anticipation:
    """One :meth:`LookaheadPolicy.analyse`: its action and the predictions behind it.

    Attributes:
        action: The policy's action (7,) in [-1, 1].
        margins: (k, 7) predicted joint margins at the k distinct horizons (the mean of the two probes).
        slope: ``dm/dσ``, the soft-minimum margin's derivative along ``direction`` [1/rad].
        direction: The unit null vector of the Jacobian (7,).
    """

    action: Observation
    margins: FloatArray
    slope: float
    direction: FloatArray


class LookaheadPolicy:
    """Eq. 13 plus anticipation (module docstring), with stable-baselines3's ``predict`` signature.

    Args:
        env: The ``bfr_gym`` env (or a wrapper of one) it acts in: each ``predict`` reads that env's current
            task, so use one policy per env and call it on that env's observations.
        config: Constants.
    """

    def __init__(self, env: gym.Env[Any, Any], config: LookaheadConfig | None = None) -> None:
        base = env.unwrapped
        if not isinstance(base, BoundedRedundancyEnv):
            raise TypeError(f"LookaheadPolicy needs a bfr_gym env, got {type(base).__name__}")
        self.env, self.config = base, config or LookaheadConfig()
        self.eq13 = JointLimitAvoidancePolicy.for_env(
            env, critical_fraction=self.config.critical_fraction, gain=self.config.eq13_gain
        )
        self.chain = compiled_robot(base.kinematics).chain
        self.lower, self.upper = base.lower_limits, base.upper_limits

    def predict(
        self, observation: Observation, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[Observation, Any]:
        return self.analyse(observation).action, state

    def analyse(self, observation: Observation) -> Anticipation:
        """The action for ``observation`` and what it was computed from (for learned residuals on top)."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim != 1:
            raise ValueError(f"LookaheadPolicy acts on one observation of its env, got shape {obs.shape}")
        if self.env.task is None:
            raise gym.error.ResetNeeded("reset the env before asking LookaheadPolicy for an action")
        action, _ = self.eq13.predict(observation)
        q = joint_positions(obs, self.lower, self.upper)
        now = float(obs[SLICES["progress"]][0]) * self.env.task.timing.duration
        direction, probe = self.null_vector(q), self.config.probe
        plus = self.joint_margins(self.predicted_configurations(q + probe * direction, now))
        minus = self.joint_margins(self.predicted_configurations(q - probe * direction, now))
        slope = (self.soft_minimum(plus) - self.soft_minimum(minus)) / (2.0 * probe)
        qdot = self.config.gain * slope * direction
        result: Observation = np.clip(action + qdot / self.env.null_space_speed, -1.0, 1.0).astype(np.float32)
        return Anticipation(action=result, margins=0.5 * (plus + minus), slope=slope, direction=direction)

    def null_vector(self, q: FloatArray) -> FloatArray:
        """Unit vector (7,) spanning the null space of the TCP Jacobian at ``q`` (its last right-singular
        vector; the sign does not matter, the slope along it changes sign with it)."""
        p, _, joint_positions, joint_axes = forward_kinematics(q, self.chain)
        vector: FloatArray = np.linalg.svd(tcp_jacobian(p, joint_positions, joint_axes))[2][-1]
        return vector

    def predicted_margin(self, q: FloatArray, now: float) -> float:
        """Soft minimum of the joint margins (1 at mid-range, 0 at a limit, negative beyond) of the
        configurations the path from time ``now`` [s] on takes the arm to from ``q`` without self-motion."""
        return self.soft_minimum(self.joint_margins(self.predicted_configurations(q, now)))

    def predicted_configurations(self, q: FloatArray, now: float) -> FloatArray:
        """(k, 7) configurations at the distinct times ``min(now + horizon, end)``, in time order [rad]."""
        assert self.env.task is not None, "reset the env first"  # analyse() checks it
        timing = self.env.task.timing
        times = sorted({min(now + h, timing.duration) for h in self.config.horizons})
        targets = [timing.target(t) for t in times]
        configurations: FloatArray = follow_poses(
            self.env.kinematics,
            np.array([p for _, p, _, _ in targets]),
            np.array([quat for _, _, quat, _ in targets]),
            q,
            self.config.iterations,
        )
        return configurations

    def joint_margins(self, configurations: FloatArray) -> FloatArray:
        """Per joint margin of each configuration: 1 at mid-range, 0 at a limit, negative beyond."""
        half_range = 0.5 * (self.upper - self.lower)
        margins: FloatArray = np.minimum(configurations - self.lower, self.upper - configurations) / half_range
        return margins

    def soft_minimum(self, margins: FloatArray) -> float:
        """Soft minimum (the configured temperature) over all entries of ``margins``."""
        temperature = self.config.temperature
        return float(-temperature * np.log(np.sum(np.exp(-margins / temperature))))
