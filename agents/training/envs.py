"""The training envs of ``scripts/train.py``: all stepped in one compiled call (the native vector env) or one
process each, and closed cleanly also after a Ctrl-C that came while a step was in flight."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any, Final

import gymnasium as gym
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

import bfr_gym
from agents.training.ppo_config import PPOConfig
from agents.training.repulsion_vec import RepulsionResidualVecEnv, SwivelResidualVecEnv
from agents.training.sb3_vec import LookaheadResidualVecEnv, NativeVecEnv, training_kwargs
from agents.training.wrappers import CostPenalty, RetryReset

#: How long to wait for a worker's step result that may be in flight when closing after Ctrl-C [s].
STEP_RESULT_WAIT: Final = 2.0


def make_training_env(
    env_id: str,
    env_kwargs: dict[str, Any],
    margin_reward: float | None = None,
    cost_penalty: float = 0.0,
    failure_reward: float | None = None,
    config: PPOConfig | None = None,
    hard_seeds: list[int] | None = None,
) -> gym.Env[Any, Any]:
    """One training env (``gymnasium.make`` + :class:`RetryReset` + :class:`CostPenalty` + SB3's
    ``Monitor``), for ``DummyVecEnv`` or ``SubprocVecEnv``; ``margin_reward`` and ``failure_reward``
    override ``RewardWeights.margin`` and ``RewardWeights.failure``; a ``config`` with policy 'lookahead'
    wraps it in :class:`agents.policies.residual.LookaheadResidualEnv` (replaying ``hard_seeds``), one with policy
    'repulsion' or 'swivel' in its residual wrapper (:func:`validation_env`).

    In a worker process it registers the envs itself (``import bfr_gym``) and ignores SIGINT: on Ctrl-C the
    main process saves its work and closes the workers.
    """
    import multiprocessing
    import signal

    import bfr_gym  # noqa: F401  (a fresh worker process has not registered the ids yet)

    if multiprocessing.parent_process() is not None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    env: gym.Env[Any, Any] = RetryReset(gym.make(env_id, **training_kwargs(env_kwargs, margin_reward, failure_reward)))
    if config is not None and config.policy == "lookahead":
        from agents.policies.residual import LookaheadResidualEnv

        fraction = config.hard_fraction if hard_seeds else 0.0
        env = LookaheadResidualEnv(
            env, config.residual_scale, config.residual_cost, hard_seeds, fraction, config.residual_gate
        )
    else:  # the obstacle residuals have no training-only terms
        env = validation_env(env, config)
    if cost_penalty:
        env = CostPenalty(env, cost_penalty)
    return Monitor(env)


def validation_env(env: gym.Env[Any, Any], config: PPOConfig | None) -> gym.Env[Any, Any]:
    """``env`` as ``config``'s policy acts on it in the periodic validation: in its residual wrapper, if any, without
    the training-only terms (residual cost, replayed hard tasks)."""
    if config is not None and config.policy == "lookahead":
        from agents.policies.residual import LookaheadResidualEnv

        return LookaheadResidualEnv(env, config.residual_scale, gate_margin=config.residual_gate)
    if config is not None and config.policy == "repulsion":
        from agents.policies.obstacle_residual import RepulsionResidualEnv

        return RepulsionResidualEnv(env, config.residual_scale)
    if config is not None and config.policy == "swivel":
        from agents.policies.swivel_residual import SwivelResidualEnv

        return SwivelResidualEnv(env, config.residual_scale)
    return env


def runs_native(env_id: str, env_kwargs: dict[str, Any], vec: str = "auto") -> bool:
    """Whether :func:`make_vec_env` steps the envs in this process, in the native vector env (``vec`` 'native', or
    'auto' on an id that has one: faster than one worker process per env on both plants, docs/results/speed.md),
    rather than one worker process each. ``env_kwargs`` are the env's (kept for callers that decide per plant)."""
    return vec == "native" or (vec == "auto" and env_id in bfr_gym.NATIVE_VECTOR_IDS)


def make_vec_env(
    env_id: str,
    env_kwargs: dict[str, Any],
    n_envs: int,
    config: PPOConfig | None,
    vec: str = "auto",
    hard_seeds: list[int] | None = None,
) -> VecEnv:
    """``n_envs`` training envs with ``config``'s training-only reward terms and, for policy 'lookahead', its
    residual wrapper (replaying ``hard_seeds``); seeded later by PPO (``seed + i``). ``vec``: see ``--vec``."""
    margin = None if config is None else config.margin_reward
    penalty = 0.0 if config is None else config.cost_penalty
    failure = None if config is None else config.failure_reward
    if runs_native(env_id, env_kwargs, vec):
        kwargs = training_kwargs(env_kwargs, margin, failure)
        if config is not None and config.policy == "repulsion":
            return RepulsionResidualVecEnv(NativeVecEnv(env_id, n_envs, kwargs, penalty), config.residual_scale)
        if config is not None and config.policy == "swivel":
            return SwivelResidualVecEnv(NativeVecEnv(env_id, n_envs, kwargs, penalty), config.residual_scale)
        if config is None or config.policy != "lookahead":
            return NativeVecEnv(env_id, n_envs, kwargs, cost_penalty=penalty)
        fraction = config.hard_fraction if hard_seeds else 0.0
        native = NativeVecEnv(env_id, n_envs, kwargs, penalty, hard_seeds=hard_seeds, hard_fraction=fraction)
        return LookaheadResidualVecEnv(native, config.residual_scale, config.residual_cost, config.residual_gate)
    factories: list[Callable[[], gym.Env[Any, Any]]] = [
        partial(make_training_env, env_id, env_kwargs, margin, penalty, failure, config, hard_seeds)
        for _ in range(n_envs)
    ]
    return SubprocVecEnv(factories) if n_envs > 1 else DummyVecEnv(factories)


def close_vec_env(venv: VecEnv) -> None:
    """Close ``venv``, also after a Ctrl-C that came while a step was in flight, or after a worker died.

    ``SubprocVecEnv.close`` would wait for a step result from every worker, but an interrupted
    ``step_wait`` may already have received some of them: that wait never ends. Collect only what is there,
    and stop workers that can no longer answer.
    """
    if isinstance(venv, SubprocVecEnv) and not venv.closed:
        if venv.waiting:
            for remote in venv.remotes:
                try:
                    if remote.poll(STEP_RESULT_WAIT):
                        remote.recv()
                except (EOFError, OSError):
                    pass
            venv.waiting = False
        if not all(process.is_alive() for process in venv.processes):
            for process in venv.processes:
                process.terminate()
                process.join()
            for remote in venv.remotes:
                remote.close()
            venv.closed = True
            return
    venv.close()
