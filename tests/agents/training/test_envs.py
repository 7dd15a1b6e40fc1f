"""agents/training/envs.py: the vec env each ``--vec`` kind makes, for the plain policy and the lookahead residual."""

import gymnasium as gym
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import bfr_gym  # noqa: F401 (registers the ids)
from agents.policies.obstacle_residual import RepulsionResidualEnv
from agents.policies.residual import LookaheadResidualEnv
from agents.training.envs import make_vec_env, validation_env
from agents.training.ppo_config import PPOConfig
from agents.training.sb3_vec import LookaheadResidualVecEnv, NativeVecEnv


def test_vec_kinds_make_the_vec_envs_they_name():
    """``--vec auto`` is the native vector env (both plants), ``subproc`` worker processes."""
    env_id, plain = "bfr_gym/LineTracking-v2", PPOConfig(policy="residual")
    for kwargs, vec, kind in (
        ({}, "auto", NativeVecEnv),
        ({}, "native", NativeVecEnv),
        ({}, "subproc", DummyVecEnv),
        ({"plant": "dynamic"}, "auto", NativeVecEnv),
        ({"plant": "dynamic"}, "subproc", DummyVecEnv),
    ):
        venv = make_vec_env(env_id, kwargs, 1, plain, vec)
        assert type(venv) is kind, (kwargs, vec)
        venv.close()
    venv = make_vec_env(env_id, {}, 2, plain, "subproc")
    assert isinstance(venv, SubprocVecEnv)
    venv.close()


def test_the_lookahead_residual_runs_native_where_it_applies():
    env_id, residual = "bfr_gym/RandomLine-v3", PPOConfig(policy="lookahead", hard_fraction=0.5)
    for kwargs, hard_seeds, vec, kind in (
        ({}, None, "auto", LookaheadResidualVecEnv),
        ({}, [3, 4], "native", LookaheadResidualVecEnv),
        ({"plant": "dynamic"}, [3, 4], "auto", LookaheadResidualVecEnv),
    ):
        venv = make_vec_env(env_id, kwargs, 1, residual, vec, hard_seeds)
        assert type(venv) is kind, (kwargs, vec)
        venv.close()


def test_the_validation_env_is_the_residual_policy_s_without_its_training_terms():
    env = gym.make("bfr_gym/RandomLine-v3")
    assert validation_env(env, None) is env and validation_env(env, PPOConfig(policy="mlp")) is env
    wrapped = validation_env(env, PPOConfig(policy="lookahead", hard_fraction=0.5, residual_cost=0.1))
    assert isinstance(wrapped, LookaheadResidualEnv) and wrapped.env is env
    assert wrapped.replay.fraction == 0.0 and wrapped.residual_cost == 0.0  # no replay, no penalty
    obstacle = gym.make("bfr_gym/ObstacleLine-v3")
    repulsion = validation_env(obstacle, PPOConfig(policy="repulsion", residual_scale=0.25))
    assert isinstance(repulsion, RepulsionResidualEnv) and repulsion.scale == 0.25
