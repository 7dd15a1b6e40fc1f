"""The closest-point obstacle repulsion: eq. 13 far from obstacles, self-motion away from them near one."""

import gymnasium as gym
import numpy as np
import pytest

import bfr_gym  # noqa: F401
from agents.policies.baselines import JointLimitAvoidancePolicy
from agents.policies.lookahead import LookaheadPolicy
from agents.policies.obstacle_avoidance import ObstacleRepulsionPolicy, RepulsionConfig
from bfr_gym.errors import ConfigurationError


def _near_obstacle(env, policy, seed=0):
    """Step the zero policy until a geom is inside the repulsion's influence; the observation then."""
    obs, info = env.reset(seed=seed)
    while info["clearance"] >= policy.config.influence:
        obs, _, terminated, truncated, info = env.step(np.zeros(7, np.float32))
        assert not (terminated or truncated)
    return obs, info


def test_far_from_obstacles_it_is_its_prior():
    env = gym.make("bfr_gym/ObstacleLine-v3")
    obs, info = env.reset(seed=0)
    assert info["clearance"] > 0.01
    for prior, expected in (("eq13", JointLimitAvoidancePolicy.for_env(env)), ("lookahead", LookaheadPolicy(env))):
        policy = ObstacleRepulsionPolicy(env, RepulsionConfig(influence=0.01, prior=prior))
        np.testing.assert_array_equal(policy.predict(obs)[0], expected.predict(obs)[0])


def test_near_an_obstacle_its_self_motion_raises_the_clearance():
    env = gym.make("bfr_gym/ObstacleLine-v3")
    policy = ObstacleRepulsionPolicy(env, RepulsionConfig(influence=0.1, prior="eq13"))
    obs, _ = _near_obstacle(env, policy)
    base = env.unwrapped
    state = base.snapshot()
    _, _, _, _, pushed = env.step(policy.predict(obs)[0])
    base.restore(state)
    _, _, _, _, drifting = env.step(JointLimitAvoidancePolicy.for_env(env).predict(obs)[0])
    assert pushed["clearance"] > drifting["clearance"]
    assert policy.predict(np.stack([obs, obs]))[0].shape == (2, 7)


def test_it_needs_an_obstacle_env_and_sane_constants():
    with pytest.raises(ConfigurationError, match="obstacle env"):
        ObstacleRepulsionPolicy(gym.make("bfr_gym/RandomLine-v3"))
    with pytest.raises(ConfigurationError, match="influence > 0"):
        RepulsionConfig(influence=0.0)
    with pytest.raises(ConfigurationError, match="prior must be one of"):
        RepulsionConfig(prior="magic")
