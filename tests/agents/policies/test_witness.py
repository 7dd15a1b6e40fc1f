"""Tracking the obstacle sampler's witness: the certificate is a solution in the simulator, not only on paper."""

import gymnasium as gym
import numpy as np
import pytest

import bfr_gym  # noqa: F401
from agents.policies.witness import WitnessPolicy
from bfr_gym.errors import ConfigurationError


@pytest.mark.parametrize("robot", ["lwr4plus", "iiwa14", "panda"])
def test_tracking_the_witness_solves_most_tasks(robot):
    """Most, not all: the witness is checked at 25 rows of the exact path, the servo lags it during the swing."""
    env = gym.make("bfr_gym/ObstacleLine-v3", robot=robot)
    policy = WitnessPolicy(env)
    solved = 0
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        solved += bool(info["is_success"])
        assert info["bound_cost"] == 0.0
    assert solved >= 4, (robot, solved)


def test_needs_an_obstacle_env_after_reset():
    with pytest.raises(ConfigurationError, match="obstacle env"):
        WitnessPolicy(gym.make("bfr_gym/RandomLine-v3"))
    with pytest.raises(ConfigurationError, match="after reset"):
        WitnessPolicy(gym.make("bfr_gym/ObstacleLine-v3")).predict(np.zeros(94, np.float32))
