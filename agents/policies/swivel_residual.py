"""Learning only the swivel on top of the obstacle repulsion: the agent's one action is a speed along the arm's
self-motion, added to :class:`agents.policies.obstacle_avoidance.ObstacleRepulsionPolicy`'s action.

Why: a 7-joint arm on a 6-D pose task has one self-motion, the elbow's swing about the shoulder-wrist line (the
TCP Jacobian's null vector ``n``), and which way and how far to swing it is what decides an obstacle task (the
sampler's witnesses are such swings, ``docs/obstacles.md``). A seven-dimensional residual explores mostly
directions the controller projects away or that fight the repulsion; one action along ``n`` explores the
decision itself.

The env action is ``clip(prior + scale * clip(a, -1, 1) * n / max|n|, -1, 1)``; the observation is the env's with
the prior's action (7) and ``n`` (7) appended. ``n`` is signed as :func:`bfr_gym.robot.self_motion.null_vector`
signs it at the episode's start (joint 3's entry >= 0, the witnesses' sign) and kept continuous from step to step
after that, so ``a > 0`` keeps one sense of swing through an episode. Training (:class:`SwivelResidualEnv`, and
:class:`agents.training.repulsion_vec.SwivelResidualVecEnv` over the native vector env) and evaluation
(:class:`SwivelResidualPolicy`) share :class:`SwivelPrior`, so a trained model acts identically in all three.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from agents.policies.obstacle_avoidance import ObstacleRepulsionPolicy
from bfr_gym.envs.observation import joint_positions
from bfr_gym.robot.chain import compiled_robot
from bfr_gym.robot.self_motion import null_vector

Observation = NDArray[np.float32]
FloatArray = NDArray[np.float64]

#: Entries appended to the env's observation: the prior's action (7) and the signed null vector (7).
EXTRA: int = 14
ACTION_SPACE = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)


def augmented_space(env: gym.Env[Any, Any]) -> gym.spaces.Box:
    """The observation space of :class:`SwivelResidualEnv` on ``env``."""
    size = int(np.prod(env.observation_space.shape or (0,))) + EXTRA
    return gym.spaces.Box(-1.0, 1.0, (size,), np.float32)


class SwivelPrior:
    """One env's repulsion prior and its signed self-motion direction, continuous through an episode.

    Args:
        env: An obstacle env (``bfr_gym/ObstacleLine-v3``, possibly wrapped).
    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        self.repulsion = ObstacleRepulsionPolicy(env)
        base = env.unwrapped
        self.chain = compiled_robot(base.kinematics).chain  # type: ignore[attr-defined]
        self.lower, self.upper = base.lower_limits, base.upper_limits  # type: ignore[attr-defined]
        self.prior = np.zeros(7, dtype=np.float32)
        self.direction = np.zeros(7, dtype=np.float32)
        self._previous: FloatArray | None = None

    def start(self) -> None:
        """Forget the last episode's sign: the next :meth:`observe` signs ``n`` by the convention."""
        self._previous = None

    def observe(self, observation: Observation) -> Observation:
        """The augmented observation at the env's ``observation``; sets :attr:`prior` and :attr:`direction`."""
        obs = np.asarray(observation, dtype=np.float32)
        n = null_vector(joint_positions(obs, self.lower, self.upper), self.chain)
        if self._previous is not None and float(n @ self._previous) < 0.0:
            n = -n
        self._previous = n
        self.prior = self.repulsion.predict(obs)[0]
        self.direction = (n / np.abs(n).max()).astype(np.float32)
        return np.concatenate([obs, self.prior, n.astype(np.float32)])

    def action(self, swivel: Any, scale: float) -> Observation:
        """The env action for the agent's ``swivel`` (1,) at the last observed state."""
        a = float(np.clip(np.asarray(swivel, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        return np.clip(self.prior + scale * a * self.direction, -1.0, 1.0).astype(np.float32)


class SwivelResidualEnv(gym.Wrapper[Observation, Observation, Observation, Observation]):
    """Training wrapper: the action is the swivel speed on the repulsion, the observation the augmented one.

    Args:
        env: An obstacle env.
        scale: The swivel's largest joint speed at action 1, as a fraction of that joint's velocity limit.
    """

    def __init__(self, env: gym.Env[Any, Any], scale: float = 0.3) -> None:
        super().__init__(env)
        self.swivel, self.scale = SwivelPrior(env), scale
        self.observation_space = augmented_space(env)  # type: ignore[assignment]  # a Box of float32
        self.action_space = ACTION_SPACE  # type: ignore[assignment]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self.swivel.start()
        return self.swivel.observe(obs), info

    def step(self, action: Observation) -> tuple[Observation, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(self.swivel.action(action, self.scale))
        if terminated or truncated:  # nothing to act on after the end
            return np.concatenate([obs, np.zeros(EXTRA, np.float32)]), reward, terminated, truncated, info
        return self.swivel.observe(obs), reward, terminated, truncated, info


class SwivelResidualPolicy:
    """A trained swivel model acting on the plain env's observations (``predict`` as in SB3); it starts a new
    episode's sign whenever the env holds a new task.

    Args:
        env: The obstacle env it acts in.
        model: Anything with SB3's ``predict`` taking the augmented observation (a PPO trained on
            :class:`SwivelResidualEnv`).
        scale: The ``scale`` it was trained with.
    """

    def __init__(self, env: gym.Env[Any, Any], model: Any, scale: float) -> None:
        self.swivel, self.model, self.scale = SwivelPrior(env), model, scale
        self.base, self._task = env.unwrapped, None

    def predict(
        self, observation: Observation, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[Observation, Any]:
        task = self.base.task  # type: ignore[attr-defined]
        if task is not self._task:
            self.swivel.start()
            self._task = task
        swivel, _ = self.model.predict(self.swivel.observe(observation), deterministic=deterministic)
        return self.swivel.action(swivel, self.scale), state
