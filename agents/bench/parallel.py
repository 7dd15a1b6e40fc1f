"""Speed measurements of parallel stepping and of PPO training, for ``scripts/bench.py``.

Vector envs over worker processes, the two-core ceilings and PPO's learning steps per second; as in
:mod:`agents.bench.speed`, rates are medians over rounds in which the compared things take turns.
"""

from __future__ import annotations

import functools
import statistics
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from agents.common.seeds import DEFAULT_ENV_ID

#: Envs of the native vector env that PPO trains on (its rollout as long as the 1-env run's).
PPO_NATIVE_ENVS = 8


def _make_random_line() -> gym.Env[Any, Any]:
    import bfr_gym  # noqa: F401  (worker processes register the ids on import)

    return gym.make(DEFAULT_ENV_ID)


def _busy_work(seconds: float) -> int:
    """Pure-Python work for ``seconds``: how many loop rounds fit (the machine's own parallelism)."""
    rounds, end = 0, time.perf_counter() + seconds
    while time.perf_counter() < end:
        sum(i * i for i in range(200))
        rounds += 1
    return rounds


def parallel_ceiling_2(budget_s: float) -> float:
    """Work done by 2 independent busy processes over 1: the most any 2-process scheme can gain here."""
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    with context.Pool(2) as pool:
        pool.map(_busy_work, [0.1, 0.1])  # start both workers
        one = pool.apply(_busy_work, (budget_s,))
        two = sum(pool.map(_busy_work, [budget_s, budget_s]))
    return two / one


def vec_steps_per_s(
    budget_s: float, rounds: int = 5, factory: Callable[[], gym.Env[Any, Any]] | None = None
) -> tuple[float, float]:
    """Total steps per second of 1 and of 2 SubprocVecEnv worker processes on RandomLine-v3 (or the envs of
    ``factory``; random actions, resets included): medians over ``rounds`` rounds in which the two take turns."""
    from stable_baselines3.common.vec_env import SubprocVecEnv

    rng = np.random.default_rng(0)
    make = _make_random_line if factory is None else factory
    vec_envs = [SubprocVecEnv([make for _ in range(workers)]) for workers in (1, 2)]
    samples: list[list[float]] = [[], []]
    try:
        for envs in vec_envs:
            envs.seed(0)
            envs.reset()
            for _ in range(20):  # warm-up
                envs.step(np.zeros((envs.num_envs, 7), dtype=np.float32))
        for _ in range(rounds):
            for envs, rates in zip(vec_envs, samples, strict=True):
                steps, start = 0, time.perf_counter()
                while steps == 0 or time.perf_counter() - start < budget_s / rounds / 2:
                    for _ in range(50):
                        envs.step(rng.uniform(-1, 1, size=(envs.num_envs, 7)).astype(np.float32))
                    steps += 50 * envs.num_envs
                rates.append(steps / (time.perf_counter() - start))
    finally:
        for envs in vec_envs:
            envs.close()
    return statistics.median(samples[0]), statistics.median(samples[1])


def ppo_steps_per_s(budget_s: float, rounds: int = 2) -> tuple[float, float]:
    """stable-baselines3 PPO (the residual policy on eq. 13 as trained by default before commit 7069f25 of
    2026-12-22, so that the figure stays comparable across versions; rollouts of 256 steps, minibatches of 64)
    learning steps per second on RandomLine-v3: ``(one env in DummyVecEnv, PPO_NATIVE_ENVS envs in the native
    vector env)``, medians over ``rounds`` rounds in which the two take turns."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.training.ppo import make_model
    from agents.training.ppo_config import PPOConfig
    from agents.training.sb3_vec import NativeVecEnv

    # The defaults of PPOConfig before commit 7069f25, but minibatches of 64.
    config = PPOConfig(policy="residual", batch_size=64, gamma=0.99, gae_lambda=0.95, target_kl=0.05)
    models = [
        make_model(DummyVecEnv([_make_random_line]), config.with_overrides({"n_steps": 256}), seed=0, device="cpu"),
        make_model(
            NativeVecEnv(DEFAULT_ENV_ID, PPO_NATIVE_ENVS),
            config.with_overrides({"n_steps": 256 // PPO_NATIVE_ENVS}),
            seed=0,
            device="cpu",
        ),
    ]
    samples: list[list[float]] = [[], []]
    for model in models:
        model.learn(256)  # warm-up: first rollout and update
    for _ in range(rounds):
        for model, rates in zip(models, samples, strict=True):
            steps, start = 0, time.perf_counter()
            while steps == 0 or time.perf_counter() - start < budget_s / rounds / 2:
                model.learn(256, reset_num_timesteps=False)
                steps += 256
            rates.append(steps / (time.perf_counter() - start))
    for model in models:
        env = model.get_env()
        if env is not None:
            env.close()
    return statistics.median(samples[0]), statistics.median(samples[1])


class StandInEnv(gym.Env[np.ndarray, np.ndarray]):
    """An env that only spends ``step_s`` seconds of CPU per step and returns an empty info, with the
    shapes of RandomLine's spaces and an episode of 90 steps (its length under random actions): what
    SubprocVecEnv's lockstep costs with nothing to compute and nothing to send."""

    def __init__(self, step_s: float) -> None:
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (62,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (7,), np.float32)
        self._step_s, self._steps = step_s, 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._steps = 0
        return np.zeros(62, np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        end = time.perf_counter() + self._step_s
        while time.perf_counter() < end:
            pass
        self._steps += 1
        return np.zeros(62, np.float32), 0.0, False, self._steps >= 90, {}


def subproc_ceiling_2(step_us: float, budget_s: float) -> float:
    """:func:`vec_steps_per_s`'s 2-worker scaling on :class:`StandInEnv` of ``step_us`` [us] per step: what
    SubprocVecEnv's lockstep and its pipes allow on this machine for an env of that cost."""
    factory = functools.partial(StandInEnv, step_us * 1e-6)
    one, two = vec_steps_per_s(budget_s, factory=factory)
    return two / one
