"""The classic null-space obstacle avoidance (Maciejewski & Klein 1985) on top of eq. 13 (or of the lookahead
policy), for the obstacle ids.

Each arm geom nearer to an obstacle than ``influence`` is pushed away from it at its nearest point ``p`` with the
speed ``v = gain (influence - d) / influence`` along the direction away from the obstacle, mapped into joint space
through that point's Jacobian ``J_p`` restricted to the self-motion of the full 6 x 7 TCP Jacobian ``J``:

    q̇_n = prior(q) + Σ_p n · (a_pᵀ v_p) / (a_pᵀ a_p + λ²),    a_p = J_p n,

with ``n`` the unit null vector of ``J`` (the self-motion that keeps the whole TCP pose), which is what
``(J_p N)⁺ v_p`` is for a one-dimensional null space ``N = n nᵀ``, damped by ``λ``. The controller then projects
``q̇_n`` into the null space of its constrained rows and saturates it, so the path's bounds hold as for any action.

It reads the obstacles from the env (their geoms in its MuJoCo model; the distances and nearest points are
MuJoCo's ``mj_geomDistance``) and the configuration from the observation: a reactive, model-based hand-coded
policy, not learned. Its defaults are the best of the constants tried on validation seeds (docs/obstacles.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final

import gymnasium as gym
import mujoco
import numpy as np
from numpy.typing import NDArray

from agents.policies.baselines import JointLimitAvoidancePolicy
from agents.policies.lookahead import LookaheadPolicy
from bfr_gym.envs.observation import joint_positions
from bfr_gym.envs.obstacle_line import ObstacleLineEnv
from bfr_gym.errors import ConfigurationError

FloatArray = NDArray[np.float64]
Observation = NDArray[np.float32]


#: What :attr:`RepulsionConfig.prior` accepts.
PRIORS: Final = ("eq13", "lookahead")


@dataclass(frozen=True)
class RepulsionConfig:
    """Constants of :class:`ObstacleRepulsionPolicy`.

    Attributes:
        influence: Distance below which an obstacle repels a geom [m].
        gain: Repulsive speed of a geom's nearest point at contact [m/s].
        damping: ``λ`` of the damped inverse [m/rad].
        nearest_only: Repel only the geom nearest to an obstacle (the critical point), not every geom in range.
        prior: What the repulsion is added to: ``"eq13"`` (the paper's joint-limit avoidance) or ``"lookahead"``
            (:class:`agents.policies.lookahead.LookaheadPolicy`, eq. 13 with anticipation of the joint margins along
            the path).
    """

    influence: float = 0.05
    gain: float = 2.0
    damping: float = 0.1
    nearest_only: bool = False
    prior: str = "lookahead"

    def __post_init__(self) -> None:
        if not (self.influence > 0.0 and self.gain >= 0.0 and self.damping > 0.0):
            raise ConfigurationError(f"RepulsionConfig needs influence > 0, gain >= 0, damping > 0; got {self}")
        if self.prior not in PRIORS:
            raise ConfigurationError(f"RepulsionConfig.prior must be one of {PRIORS}, got {self.prior!r}")


class ObstacleRepulsionPolicy:
    """Eq. 13 (or the lookahead) plus closest-point repulsion through the null space, with SB3's ``predict``.

    Args:
        env: An obstacle env (``bfr_gym/ObstacleLine-v3``, possibly wrapped): its model holds the obstacles.
        config: The constants; default :class:`RepulsionConfig`.
    """

    def __init__(self, env: gym.Env[Any, Any], config: RepulsionConfig | None = None) -> None:
        base = env.unwrapped
        if not isinstance(base, ObstacleLineEnv):
            raise ConfigurationError(f"ObstacleRepulsionPolicy needs an obstacle env, got {type(base).__name__}")
        self.config = config or RepulsionConfig()
        self.world, self.model = base.world, base.model
        self.data = mujoco.MjData(self.model)
        self.prior: JointLimitAvoidancePolicy | LookaheadPolicy = (
            LookaheadPolicy(env) if self.config.prior == "lookahead" else JointLimitAvoidancePolicy.for_env(env)
        )
        self.lower, self.upper = base.lower_limits, base.upper_limits
        self.null_space_speed = base.null_space_speed
        self._site = self.model.site("tcp").id
        self._jacp, self._jacr = np.zeros((3, 7)), np.zeros((3, 7))

    def predict(
        self,
        observation: Observation,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Observation, Any]:
        obs = np.asarray(observation)
        if obs.ndim == 2:
            return np.stack([self.predict(row)[0] for row in obs]), state
        q = joint_positions(obs, self.lower, self.upper)
        prior = self.prior.predict(obs)[0].astype(np.float64) * self.null_space_speed
        qdot_n = prior + self.repulsion(q)
        return np.clip(qdot_n / self.null_space_speed, -1.0, 1.0).astype(np.float32), state

    def repulsion(self, q: FloatArray) -> FloatArray:
        """The repulsive self-motion alone [rad/s] (7,) at ``q`` [rad] (7,); zero beyond the influence distance."""
        model, data, cfg = self.model, self.data, self.config
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        distance, direction, points = self.world.distances(data)
        near = np.flatnonzero(distance < cfg.influence)
        if cfg.nearest_only and near.size > 1:
            near = near[np.argmin(distance[near])][None]
        qdot = np.zeros(7)
        if near.size == 0:
            return qdot
        mujoco.mj_jacSite(model, data, self._jacp, self._jacr, self._site)
        n = np.linalg.svd(np.vstack([self._jacp, self._jacr]))[2][-1]
        for i in near.tolist():
            body = int(model.geom_bodyid[self.world.arm_geoms[i]])
            mujoco.mj_jac(model, data, self._jacp, None, points[i, :3], body)
            a = self._jacp @ n
            v = -direction[i] * cfg.gain * (cfg.influence - distance[i]) / cfg.influence
            qdot += n * float(a @ v) / (float(a @ a) + cfg.damping**2)
        return qdot
