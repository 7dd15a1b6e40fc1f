"""The obstacle ids' residuals over their native vector env: the repulsion residual
(:class:`agents.policies.obstacle_residual.RepulsionResidualEnv`) and the swivel
(:class:`agents.policies.swivel_residual.SwivelResidualEnv`); each env's prior from its own obstacles, then one
compiled step for all of them."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from agents.policies import swivel_residual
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


class SwivelResidualVecEnv(VecEnvWrapper):
    """:class:`~agents.policies.swivel_residual.SwivelResidualEnv` for every env of ``venv``: each env's one
    action is a swing along its self-motion on its own repulsion prior, its sign restarted with each episode.

    Args:
        venv: The native envs of an obstacle id.
        scale: The swivel's largest joint speed at action 1, as a fraction of that joint's velocity limit.
    """

    def __init__(self, venv: NativeVecEnv, scale: float = 0.3) -> None:
        envs = venv.native.envs
        super().__init__(venv, swivel_residual.augmented_space(envs[0]), swivel_residual.ACTION_SPACE)
        self.priors = [swivel_residual.SwivelPrior(env) for env in envs]
        self.scale = scale

    def reset(self) -> VecEnvObs:
        obs = self.venv.reset()
        assert isinstance(obs, np.ndarray)
        for prior in self.priors:
            prior.start()
        return np.stack([prior.observe(row) for prior, row in zip(self.priors, obs, strict=True)])

    def step_async(self, actions: NDArray[Any]) -> None:
        self.venv.step_async(np.stack([p.action(a, self.scale) for p, a in zip(self.priors, actions, strict=True)]))

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        assert isinstance(obs, np.ndarray)
        extra = np.zeros(swivel_residual.EXTRA, np.float32)
        for k in np.flatnonzero(dones):  # as the single wrapper: nothing to act on after the end
            terminal = np.asarray(infos[k]["terminal_observation"], dtype=np.float32)
            infos[k]["terminal_observation"] = np.concatenate([terminal, extra])
            self.priors[k].start()  # obs[k] is the next episode's first
        return np.stack([p.observe(row) for p, row in zip(self.priors, obs, strict=True)]), rewards, dones, infos
