"""The residual on the obstacle repulsion: a zero residual is the repulsion, and training and evaluation agree."""

import gymnasium as gym
import numpy as np

import bfr_gym  # noqa: F401
from agents.policies.learned import learned_policy
from agents.policies.obstacle_avoidance import ObstacleRepulsionPolicy
from agents.policies.obstacle_residual import RepulsionResidualEnv, RepulsionResidualPolicy, augmented_space

ID = "bfr_gym/ObstacleLine-v3"


class _Constant:
    """A stand-in model whose residual is always ``value``."""

    def __init__(self, value):
        self.value = np.asarray(value, dtype=np.float32)

    def predict(self, observation, deterministic=True):
        assert observation.shape == augmented_space(gym.make(ID)).shape
        return self.value, None


def test_a_zero_residual_replays_the_repulsion_and_the_policy_matches_the_wrapper():
    plain, wrapped = gym.make(ID), RepulsionResidualEnv(gym.make(ID), scale=0.5)
    repulsion = ObstacleRepulsionPolicy(plain)
    obs, _ = plain.reset(seed=4)
    augmented, _ = wrapped.reset(seed=4)
    assert wrapped.observation_space.contains(augmented)
    np.testing.assert_array_equal(augmented[:-7], obs)
    for _ in range(30):
        action = repulsion.predict(obs)[0]
        np.testing.assert_array_equal(augmented[-7:], action)
        obs, _, done, _, _ = plain.step(action)
        augmented, _, wrapped_done, _, _ = wrapped.step(np.zeros(7, np.float32))
        np.testing.assert_array_equal(augmented[:-7], obs)
        assert done == wrapped_done
        if done:
            break


def test_the_evaluation_policy_adds_the_scaled_residual():
    env = gym.make(ID)
    obs, _ = env.reset(seed=2)
    policy = RepulsionResidualPolicy(env, _Constant(np.full(7, 0.2)), scale=0.5)
    prior = ObstacleRepulsionPolicy(env).predict(obs)[0]
    np.testing.assert_allclose(policy.predict(obs)[0], np.clip(prior + 0.1, -1, 1), atol=1e-7)


def test_learned_policy_wraps_a_repulsion_model():
    model = _Constant(np.zeros(7))
    model.bfr_config = {"policy": "repulsion", "residual_scale": 0.5}
    assert isinstance(learned_policy(gym.make(ID), model), RepulsionResidualPolicy)
