"""agents/training/envs.py: the vec env each ``--vec`` kind makes, for the plain policy and the lookahead residual."""

from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import bfr_gym  # noqa: F401 (registers the ids)
from agents.training.envs import make_vec_env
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
