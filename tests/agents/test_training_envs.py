"""agents/training_envs.py: the vec env each ``--vec`` kind makes."""

from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import bfr_gym  # noqa: F401 (registers the ids)
from agents.ppo import PPOConfig
from agents.sb3_vec import NativeVecEnv
from agents.training_envs import make_vec_env


def test_vec_kinds_make_the_vec_envs_they_name():
    """``--vec auto`` is the native vector env where it applies (the kinematic plant), else worker processes."""
    env_id = "bfr_gym/LineTracking-v1"
    for kwargs, vec, kind in (
        ({}, "auto", NativeVecEnv),
        ({}, "native", NativeVecEnv),
        ({}, "subproc", DummyVecEnv),
        ({"plant": "dynamic"}, "auto", DummyVecEnv),
    ):
        venv = make_vec_env(env_id, kwargs, 1, PPOConfig(), vec)
        assert type(venv) is kind, (kwargs, vec)
        venv.close()
    venv = make_vec_env(env_id, {}, 2, PPOConfig(), "subproc")
    assert isinstance(venv, SubprocVecEnv)
    venv.close()
