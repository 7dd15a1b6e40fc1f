"""The eq. 13 baseline and the zero policy, through the environments, as in the paper's Section 5."""

import gymnasium as gym
import numpy as np
import pytest

from agents import JointLimitAvoidancePolicy, ZeroPolicy
from bfr_gym.control.equations import joint_limit_avoidance
from bfr_gym.robot.lwr4 import position_limits, velocity_limits


def run_episode(env, policy, seed=0):
    obs, info = env.reset(seed=seed)
    while True:
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return info


@pytest.mark.parametrize(("free_axes", "succeeds"), [("none", False), ("ry", True), ("full", True)])
def test_baseline_on_line_tracking_matches_the_paper(free_axes, succeeds):
    env = gym.make("bfr_gym/LineTracking-v2", free_axes=free_axes)
    info = run_episode(env, JointLimitAvoidancePolicy.for_env(env))
    assert info["is_success"] is succeeds
    if not succeeds:
        assert info["joint_limit_reached"] == 4  # q4, as in Fig. 1
    assert info["cost"] == 0.0


def test_zero_policy_fails_where_the_baseline_succeeds():
    env = gym.make("bfr_gym/LineTracking-v2", free_axes="ry")
    info = run_episode(env, ZeroPolicy())
    assert info["is_success"] is False and info["joint_limit_reached"] == 4


def test_baseline_action_is_eq13_scaled_and_batched():
    lower, upper = position_limits()
    policy = JointLimitAvoidancePolicy()
    q = np.array([0.95, -0.95, 0.5, 0.92, 0.0, -0.99, 0.1]) * upper
    obs = np.zeros((2, 62), dtype=np.float32)
    obs[:, :7] = q / upper
    action, state = policy.predict(obs)
    assert action.shape == (2, 7) and action.dtype == np.float32 and state is None
    expected = np.clip(joint_limit_avoidance(q, lower, upper, 0.9, 10.0) / velocity_limits(), -1, 1)
    np.testing.assert_allclose(action[0], expected, atol=1e-6)
    assert action[0, 4] == 0.0 and action[0, 0] < 0 and action[0, 1] > 0


def test_zero_policy_shapes():
    action, _ = ZeroPolicy().predict(np.zeros(62, dtype=np.float32))
    assert action.shape == (7,) and not action.any()
