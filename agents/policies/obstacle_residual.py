"""Residual learning on the obstacle repulsion: the agent's action corrects
:class:`agents.policies.obstacle_avoidance.ObstacleRepulsionPolicy`'s, and its observation adds that prior's action.

A residual that starts at zero starts at the best hand-coded policy's success on the obstacle ids (PPOConfig
``policy = "repulsion"``). The env action is ``clip(prior + scale * clip(residual, -1, 1), -1, 1)``, as for the
lookahead residual (:func:`agents.policies.residual.combine`); training (:class:`RepulsionResidualEnv`, a wrapper) and
evaluation (:class:`RepulsionResidualPolicy`) share the code, so a trained model acts identically in both.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from agents.policies.obstacle_avoidance import ObstacleRepulsionPolicy
from agents.policies.residual import combine

Observation = NDArray[np.float32]


def augmented_space(env: gym.Env[Any, Any]) -> gym.spaces.Box:
    """The observation space of :class:`RepulsionResidualEnv` on ``env``: the env's and the prior's action (7)."""
    size = int(np.prod(env.observation_space.shape or (0,))) + 7
    return gym.spaces.Box(-1.0, 1.0, (size,), np.float32)


def augmented(observation: Observation, prior: Observation) -> Observation:
    """The residual's input: the env's observation with the prior's action (7,) appended, float32."""
    return np.concatenate([np.asarray(observation, dtype=np.float32), prior]).astype(np.float32)


class RepulsionResidualEnv(gym.Wrapper[Observation, Observation, Observation, Observation]):
    """Training wrapper: actions are residuals on the repulsion, observations the augmented ones.

    Args:
        env: An obstacle env (``bfr_gym/ObstacleLine-v3``, possibly wrapped).
        scale: Residual magnitude at action 1, as a fraction of the joint velocity limits.
    """

    def __init__(self, env: gym.Env[Any, Any], scale: float = 0.5) -> None:
        super().__init__(env)
        self.prior, self.scale = ObstacleRepulsionPolicy(env), scale
        self.observation_space = augmented_space(env)  # type: ignore[assignment]  # a Box of float32
        self.action_space = gym.spaces.Box(-1.0, 1.0, (7,), np.float32)
        self._prior = np.zeros(7, dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        return self._observe(obs), info

    def _observe(self, obs: Observation) -> Observation:
        self._prior = self.prior.predict(obs)[0]
        return augmented(obs, self._prior)

    def step(self, action: Observation) -> tuple[Observation, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(combine(self._prior, action, self.scale))
        if terminated or truncated:  # nothing to act on after the end: the prior's part is zero
            return augmented(obs, np.zeros(7, np.float32)), reward, terminated, truncated, info
        return self._observe(obs), reward, terminated, truncated, info


class RepulsionResidualPolicy:
    """A trained residual model acting on the plain env's observations (``predict`` as in SB3).

    Args:
        env: The obstacle env it acts in.
        model: Anything with SB3's ``predict`` taking the augmented observation (a PPO trained on
            :class:`RepulsionResidualEnv`).
        scale: The ``scale`` it was trained with.
    """

    def __init__(self, env: gym.Env[Any, Any], model: Any, scale: float) -> None:
        self.prior, self.model, self.scale = ObstacleRepulsionPolicy(env), model, scale

    def predict(
        self, observation: Observation, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[Observation, Any]:
        prior = self.prior.predict(observation)[0]
        residual, _ = self.model.predict(augmented(observation, prior), deterministic=deterministic)
        return combine(prior, residual, self.scale), state
