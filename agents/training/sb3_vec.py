"""stable-baselines3's ``VecEnv`` over the native vector env (:mod:`bfr_gym.envs.vector`): training and evaluation
in one process, all envs stepped in one compiled call.

It gives SB3 what ``DummyVecEnv`` over :func:`agents.training.envs.make_training_env` envs gives (autoreset in the same
step with ``terminal_observation``, ``TimeLimit.truncated``, the ``Monitor``'s ``episode`` entry, the
``CostPenalty`` and the ``RetryReset`` of a failed unseeded reset), without a Python trip per env: SB3's per-env
info dicts hold only :data:`INFO_KEYS`, the scalar entries that SB3, the callbacks and the evaluation read. For the
lookahead residual, :class:`LookaheadResidualVecEnv` over it gives what the single
:class:`agents.policies.residual.LookaheadResidualEnv` gives (replayed hard tasks included), the lookahead of all envs
in one compiled call.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable, Sequence
from typing import Any, Final

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from agents.common.seeds import TaskReplay
from agents.policies.residual import BatchFeatures, augmented_space, combine, gate, terminal_observation
from bfr_gym.envs.reward import RewardWeights
from bfr_gym.envs.vector import NativeVectorEnv
from bfr_gym.errors import ConfigurationError

#: Info entries passed on to SB3 per env and step.
INFO_KEYS: Final = (
    "joint_margin", "bound_usage", "cost", "is_success", "collision", "joint_limit_reached", "bound_stop",
    "progress", "time",
)  # fmt: skip


def training_kwargs(
    env_kwargs: dict[str, Any], margin_reward: float | None, failure_reward: float | None
) -> dict[str, Any]:
    """``env_kwargs`` with ``RewardWeights.margin`` and ``.failure`` replaced where given: the training envs'
    kwargs, here and in :func:`agents.training.envs.make_training_env`."""
    kwargs = dict(env_kwargs)
    overrides = {
        name: value for name, value in (("margin", margin_reward), ("failure", failure_reward)) if value is not None
    }
    if overrides:
        kwargs["reward_weights"] = dataclasses.replace(RewardWeights.of(kwargs.get("reward_weights")), **overrides)
    return kwargs


class NativeVecEnv(VecEnv):
    """``n_envs`` envs of ``env_id`` as one SB3 ``VecEnv`` (env ``i`` seeded ``seed + i`` by :meth:`seed`).

    Args:
        env_id: A registered bfr_gym id.
        n_envs: Number of envs.
        env_kwargs: The env's kwargs.
        cost_penalty: Subtracted from the reward of every step with ``info["cost"] > 0`` (training only).
        reset_attempts: Tries of an unseeded reset that finds no feasible task before the error is raised.
        threads: numba threads (None: one per core).
        hard_seeds: Training tasks that an ended env replays with probability ``hard_fraction``, each env
            drawing from its own :class:`agents.common.seeds.TaskReplay` (as
            :class:`agents.policies.residual.LookaheadResidualEnv`).
        hard_fraction: See ``hard_seeds``.
    """

    def __init__(
        self,
        env_id: str,
        n_envs: int,
        env_kwargs: dict[str, Any] | None = None,
        cost_penalty: float = 0.0,
        reset_attempts: int = 10,
        threads: int | None = None,
        hard_seeds: Sequence[int] | None = None,
        hard_fraction: float = 0.0,
    ) -> None:
        native = gym.make_vec(
            env_id,
            num_envs=n_envs,
            vectorization_mode="vector_entry_point",
            autoreset_mode="Disabled",
            threads=threads,
            **(env_kwargs or {}),
        )
        if not isinstance(native.unwrapped, NativeVectorEnv):
            raise ConfigurationError(f"{env_id} has no native vector env")
        self.native: NativeVectorEnv = native.unwrapped
        super().__init__(n_envs, self.native.single_observation_space, self.native.single_action_space)
        self.cost_penalty, self.reset_attempts = float(cost_penalty), reset_attempts
        self._returns, self._lengths = np.zeros(n_envs), np.zeros(n_envs, dtype=np.int64)
        self._start = time.time()
        self._actions: NDArray[Any] = np.zeros((n_envs, 7), dtype=np.float32)
        self._replays = [TaskReplay(hard_seeds, hard_fraction) for _ in range(n_envs)]

    def reset(self) -> VecEnvObs:
        seeds = None if all(seed is None for seed in self._seeds) else list(self._seeds)
        for replay, seed in zip(self._replays, seeds or [], strict=False):
            if seed is not None:
                replay.start(seed)
        obs, _ = self.native.reset(seed=seeds)
        self._reset_seeds()
        self._reset_options()
        self._returns[:], self._lengths[:] = 0.0, 0
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: NDArray[Any]) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, terminated, truncated, infos = self.native.step(self._actions)
        if self.cost_penalty:
            rewards = rewards - self.cost_penalty * (infos["cost"] > 0.0)
        self._returns += rewards
        self._lengths += 1
        dones = terminated | truncated
        columns = [infos[key].tolist() for key in INFO_KEYS]
        info_list: list[dict[str, Any]] = [dict(zip(INFO_KEYS, row, strict=True)) for row in zip(*columns, strict=True)]
        ended = np.flatnonzero(dones)
        if ended.size:
            elapsed = round(time.time() - self._start, 6)
            for k in ended:
                info = info_list[k]
                info["terminal_observation"] = obs[k]
                info["TimeLimit.truncated"] = bool(truncated[k] and not terminated[k])
                info["episode"] = {"r": round(float(self._returns[k]), 6), "l": int(self._lengths[k]), "t": elapsed}
            self._returns[ended], self._lengths[ended] = 0.0, 0
            obs = self._reset_ended(ended)
        return obs, rewards.astype(np.float32), dones, info_list

    def _reset_ended(self, ended: Iterable[int]) -> NDArray[np.float32]:
        """Reset the ended envs (unseeded, or replaying a hard task), each tried up to ``reset_attempts`` times:
        the new observations."""
        obs = np.zeros(0, dtype=np.float32)
        for k in ended:
            mask = np.zeros(self.num_envs, dtype=np.bool_)
            mask[k] = True
            for attempt in range(self.reset_attempts):
                drawn, seeds = self._replays[k].next(), None
                if drawn is not None:
                    seeds = [drawn if i == k else None for i in range(self.num_envs)]
                try:
                    obs = self.native.reset(seed=seeds, options={"reset_mask": mask})[0]
                    break
                except ConfigurationError:
                    if attempt == self.reset_attempts - 1:
                        raise
        return obs

    def close(self) -> None:
        self.native.close()

    def _envs(self, indices: VecEnvIndices) -> list[Any]:
        return [self.native.envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(env, attr_name) for env in self._envs(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for env in self._envs(indices):
            setattr(env, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        return [getattr(env, method_name)(*method_args, **method_kwargs) for env in self._envs(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper[Any, Any, Any, Any]], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[NDArray[np.uint8] | None]:
        return [None for _ in range(self.num_envs)]


class LookaheadResidualVecEnv(VecEnvWrapper):
    """:class:`agents.policies.residual.LookaheadResidualEnv` over a :class:`NativeVecEnv`: actions are residuals on the
    lookahead, observations the augmented ones, the lookahead of all envs in one compiled call.

    Args:
        venv: The native envs.
        scale: Residual magnitude at action 1, as a fraction of the joint velocity limits.
        residual_cost: Subtracted per step times ``mean((gate · residual)²)`` (training only).
        gate_margin: See :class:`agents.policies.residual.LookaheadResidualEnv`.
    """

    def __init__(
        self, venv: NativeVecEnv, scale: float = 0.5, residual_cost: float = 0.0, gate_margin: float = 0.0
    ) -> None:
        first = venv.native.envs[0]
        super().__init__(venv, augmented_space(first), gym.spaces.Box(-1.0, 1.0, (7,), np.float32))
        self.native, self.features = venv.native, BatchFeatures(first)
        self.scale, self.residual_cost, self.gate_margin = scale, residual_cost, gate_margin
        self._prior, self._scale = np.zeros((venv.num_envs, 7), dtype=np.float32), np.full((venv.num_envs, 1), scale)
        self._residual = np.zeros((venv.num_envs, 7))

    def reset(self) -> VecEnvObs:
        obs = self.venv.reset()
        assert isinstance(obs, np.ndarray)
        return self._observe(obs)

    def _observe(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        """The augmented observations; the priors and the residuals' scales for the next step."""
        tasks = self.native.tasks  # every env has started: no None among them
        self._prior, augmented, margin = self.features(obs, tasks)  # type: ignore[arg-type]
        self._scale = self.scale * gate(margin, self.gate_margin)[:, None]
        return augmented

    def step_async(self, actions: NDArray[Any]) -> None:
        self._residual = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 7), -1.0, 1.0)
        self.venv.step_async(combine(self._prior, self._residual, self._scale))

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        if self.residual_cost:
            acting = self._scale / self.scale * self._residual  # the gate's share of each env's residual
            rewards = (rewards - self.residual_cost * np.mean(acting**2, axis=1)).astype(np.float32)
        for k in np.flatnonzero(dones):  # the single wrapper's terminal observation: no lookahead after the end
            infos[k]["terminal_observation"] = terminal_observation(infos[k]["terminal_observation"])
        assert isinstance(obs, np.ndarray)
        return self._observe(obs), rewards, dones, infos
