"""agents/training/sb3_vec.py: the SB3 VecEnv over the native vector env gives what a DummyVecEnv gives."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from agents.training.envs import make_training_env
from agents.training.ppo import make_model
from agents.training.ppo_config import PPOConfig
from agents.training.sb3_vec import INFO_KEYS, LookaheadResidualVecEnv, NativeVecEnv, training_kwargs
from bfr_gym.envs.reward import RewardWeights

#: A short time limit, so that episodes end within a few steps.
KWARGS = {"max_episode_steps": 5}


@pytest.mark.parametrize("env_id", ["bfr_gym/LineTracking-v2", "bfr_gym/RandomLine-v3"])
def test_native_vec_env_equals_dummy_vec_env_of_training_envs(env_id):
    """Observations (the terminal ones too), rewards with the cost penalty and the reward overrides, dones,
    the Monitor's episode entries and the info entries passed on."""
    n, penalty, margin = 2, 0.5, 2.0
    reference = DummyVecEnv([lambda: make_training_env(env_id, KWARGS, margin, penalty, None) for _ in range(n)])
    venv = NativeVecEnv(env_id, n, training_kwargs(KWARGS, margin, None), cost_penalty=penalty)
    for envs in (reference, venv):
        envs.seed(3)
    np.testing.assert_allclose(np.asarray(venv.reset()), np.asarray(reference.reset()), atol=1e-12, rtol=0)
    rng = np.random.default_rng(0)
    episodes = 0
    for _ in range(12):
        actions = rng.uniform(-1.0, 1.0, size=(n, 7)).astype(np.float32)
        expected, actual = reference.step(actions), venv.step(actions)
        for a, b in zip(expected[:3], actual[:3], strict=True):
            assert isinstance(a, np.ndarray) and isinstance(b, np.ndarray)
            assert a.dtype == b.dtype and a.shape == b.shape
            np.testing.assert_allclose(b, a, atol=1e-6, rtol=0)  # SB3 keeps rewards as float32
        for info, reference_info in zip(actual[3], expected[3], strict=True):
            assert set(INFO_KEYS) <= set(info)
            for key in INFO_KEYS:
                assert info[key] == pytest.approx(reference_info[key], abs=1e-12), key
            assert ("episode" in info) == ("episode" in reference_info)
            if "episode" in info:
                episodes += 1
                assert info["episode"]["r"] == pytest.approx(reference_info["episode"]["r"], abs=1e-5)
                assert info["episode"]["l"] == reference_info["episode"]["l"]
                assert info["TimeLimit.truncated"] == reference_info["TimeLimit.truncated"]
                np.testing.assert_allclose(info["terminal_observation"], reference_info["terminal_observation"])
    assert episodes >= n
    reference.close()
    venv.close()


def test_vec_env_contract_and_attribute_access():
    """What SB3 checks of a VecEnv: spaces, batch shapes and dtypes, the per-env calls."""
    venv = NativeVecEnv("bfr_gym/LineTracking-v2", 3)
    assert venv.num_envs == 3 and venv.observation_space.shape == (62,) and venv.action_space.shape == (7,)
    obs = venv.reset()
    assert obs.shape == (3, 62) and obs.dtype == np.float32
    assert all(venv.observation_space.contains(row) for row in obs)
    obs, rewards, dones, infos = venv.step(np.zeros((3, 7), dtype=np.float32))
    assert rewards.shape == (3,) and rewards.dtype == np.float32 and dones.dtype == np.bool_ and len(infos) == 3
    assert venv.get_attr("control_steps_per_action") == [20, 20, 20]
    assert venv.env_method("task_axes", indices=[0]) == [("ry",)]
    venv.set_attr("reward_weights", RewardWeights(), indices=1)
    assert venv.env_is_wrapped(gym.Wrapper) == [False, False, False]
    venv.close()


def test_ppo_learns_on_it():
    venv = NativeVecEnv("bfr_gym/RandomLine-v3", 2)
    model = make_model(venv, PPOConfig(n_steps=16, batch_size=16, n_epochs=1), seed=0, device="cpu")
    model.learn(32)
    assert model.num_timesteps == 32
    venv.close()


def test_the_lookahead_residual_over_native_envs_equals_its_single_wrapper():
    """LookaheadResidualVecEnv gives what DummyVecEnv of LookaheadResidualEnv training envs gives: augmented
    observations (terminal ones too), rewards with the residual cost, dones, with the gate and replayed tasks."""
    env_id, n, pool = "bfr_gym/RandomLine-v3", 2, [7, 11]
    config = PPOConfig(policy="lookahead", residual_cost=0.5, residual_gate=0.3, hard_fraction=1.0)
    starts = [gym.make(env_id).reset(seed=seed)[0] for seed in pool]
    reference = DummyVecEnv(
        [lambda: make_training_env(env_id, KWARGS, None, 0.0, None, config, pool) for _ in range(n)]
    )
    native = NativeVecEnv(env_id, n, KWARGS, hard_seeds=pool, hard_fraction=config.hard_fraction)
    venv = LookaheadResidualVecEnv(native, config.residual_scale, config.residual_cost, config.residual_gate)
    assert venv.observation_space == reference.observation_space and venv.action_space == reference.action_space
    for envs in (reference, venv):
        envs.seed(3)
    np.testing.assert_array_equal(np.asarray(venv.reset()), np.asarray(reference.reset()))
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(25):
        residuals = rng.uniform(-1.5, 1.5, size=(n, 7)).astype(np.float32)
        expected, actual = reference.step(residuals), venv.step(residuals)
        obs = actual[0]
        assert isinstance(obs, np.ndarray)
        np.testing.assert_array_equal(obs, expected[0])
        np.testing.assert_allclose(actual[1], expected[1], atol=1e-6, rtol=0)
        np.testing.assert_array_equal(actual[2], expected[2])
        for k, (info, reference_info) in enumerate(zip(actual[3], expected[3], strict=True)):
            if "terminal_observation" in reference_info:
                ended += 1
                np.testing.assert_array_equal(info["terminal_observation"], reference_info["terminal_observation"])
                assert any(np.array_equal(obs[k][:62], start) for start in starts)  # a replayed task
    assert ended >= n
    reference.close()
    venv.close()
