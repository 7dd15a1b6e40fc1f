"""The repulsion residual (:class:`agents.policies.obstacle_residual.RepulsionResidualEnv`) over the native vector
env of an obstacle id: each env's prior from its own obstacles, then one compiled step for all of them."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from agents.policies.obstacle_avoidance import ObstacleRepulsionPolicy
from agents.policies.obstacle_residual import augmented_space
from agents.policies.residual import combine
from agents.training.sb3_vec import NativeVecEnv


class RepulsionResidualVecEnv(VecEnvWrapper):
    """Actions are residuals on each env's repulsion prior, observations the env's with that prior's action
    appended: :class:`~agents.policies.obstacle_residual.RepulsionResidualEnv` for every env of ``venv``.

    Args:
        venv: The native envs of an obstacle id.
        scale: Residual magnitude at action 1, as a fraction of the joint velocity limits.
    """

    def __init__(self, venv: NativeVecEnv, scale: float = 0.5) -> None:
        envs = venv.native.envs
        super().__init__(venv, augmented_space(envs[0]), gym.spaces.Box(-1.0, 1.0, (7,), np.float32))
        self.priors = [ObstacleRepulsionPolicy(env) for env in envs]
        self.scale = scale
        self._prior = np.zeros((venv.num_envs, 7), dtype=np.float32)

    def reset(self) -> VecEnvObs:
        obs = self.venv.reset()
        assert isinstance(obs, np.ndarray)
        return self._observe(obs)

    def _observe(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        self._prior = np.stack([prior.predict(row)[0] for prior, row in zip(self.priors, obs, strict=True)])
        return np.concatenate([obs, self._prior], axis=1).astype(np.float32)

    def step_async(self, actions: NDArray[Any]) -> None:
        self.venv.step_async(combine(self._prior, actions, self.scale))

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        for k in np.flatnonzero(dones):  # as the single wrapper: nothing to act on after the end
            terminal = np.asarray(infos[k]["terminal_observation"], dtype=np.float32)
            infos[k]["terminal_observation"] = np.concatenate([terminal, np.zeros(7, np.float32)])
        assert isinstance(obs, np.ndarray)
        return self._observe(obs), rewards, dones, infos
