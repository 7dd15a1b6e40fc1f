"""The swivel on the obstacle repulsion: zero is the repulsion, the action moves along the self-motion with a sign
kept through an episode, and training and evaluation act alike."""

import gymnasium as gym
import numpy as np

import bfr_gym  # noqa: F401
from agents.policies.learned import learned_policy
from agents.policies.obstacle_avoidance import ObstacleRepulsionPolicy
from agents.policies.swivel_residual import (
    ACTION_SPACE,
    EXTRA,
    SwivelPrior,
    SwivelResidualEnv,
    SwivelResidualPolicy,
    augmented_space,
)
from bfr_gym.envs.observation import joint_positions
from bfr_gym.robot.chain import compiled_robot, tcp_jacobian
from bfr_gym.robot.chain import forward_kinematics as fk

ID = "bfr_gym/ObstacleLine-v3"


class _Swing:
    """A stand-in model: a constant swivel, recording what it was shown."""

    def __init__(self, value):
        self.value, self.seen = np.array([value], np.float32), []

    def predict(self, observation, deterministic=True):
        self.seen.append(np.array(observation))
        return self.value, None


def test_a_zero_swivel_replays_the_repulsion():
    plain, wrapped = gym.make(ID), SwivelResidualEnv(gym.make(ID), scale=0.3)
    assert wrapped.action_space == ACTION_SPACE and wrapped.observation_space == augmented_space(plain)
    repulsion = ObstacleRepulsionPolicy(plain)
    obs, _ = plain.reset(seed=4)
    augmented, _ = wrapped.reset(seed=4)
    for _ in range(40):
        assert wrapped.observation_space.contains(augmented)
        np.testing.assert_array_equal(augmented[:-EXTRA], obs)
        action = repulsion.predict(obs)[0]
        np.testing.assert_array_equal(augmented[-EXTRA:-7], action)
        obs, _, done, _, _ = plain.step(action)
        augmented, _, wrapped_done, _, _ = wrapped.step(np.zeros(1, np.float32))
        assert done == wrapped_done
        if done:
            np.testing.assert_array_equal(augmented[-EXTRA:], 0.0)
            break


def test_the_swivel_is_the_self_motion_signed_continuously():
    env = gym.make(ID)
    base = env.unwrapped
    chain = compiled_robot(base.kinematics).chain
    swivel = SwivelPrior(env)
    obs, _ = env.reset(seed=7)
    swivel.start()
    previous = None
    for _ in range(30):
        augmented = swivel.observe(obs)
        n = augmented[-7:].astype(np.float64)
        q = joint_positions(obs, base.lower_limits, base.upper_limits)
        p, _, joints, axes = fk(q, chain)
        assert np.linalg.norm(tcp_jacobian(p, joints, axes) @ n) < 1e-5 and abs(np.linalg.norm(n) - 1) < 1e-6
        if previous is None:
            assert n[2] >= 0.0  # the convention at the start: the witnesses' sign
        else:
            assert n @ previous > 0.0  # no flip within the episode
        previous = n
        np.testing.assert_allclose(np.abs(swivel.direction).max(), 1.0, rtol=1e-6)
        action = swivel.action([0.5], 0.3)
        np.testing.assert_allclose(action, np.clip(swivel.prior + 0.15 * swivel.direction, -1, 1), atol=1e-6)
        obs, _, done, _, _ = env.step(swivel.action([1.0], 0.3))
        if done:
            break


def test_the_evaluation_policy_acts_as_the_training_wrapper_and_restarts_with_each_task():
    wrapped, env = SwivelResidualEnv(gym.make(ID), scale=0.3), gym.make(ID)
    model = _Swing(-0.7)
    policy = SwivelResidualPolicy(env, model, scale=0.3)
    for seed in (3, 3):  # the same task twice: the second episode must not inherit the first's sign
        augmented, _ = wrapped.reset(seed=seed)
        obs, _ = env.reset(seed=seed)
        for t in range(25):
            action = policy.predict(obs)[0]
            np.testing.assert_array_equal(model.seen[-1], augmented, err_msg=f"step {t}")
            obs, _, done, _, _ = env.step(action)
            augmented, _, wrapped_done, _, _ = wrapped.step(model.value)
            assert done == wrapped_done
            if done:
                break


def test_learned_policy_wraps_a_swivel_model():
    model = _Swing(0.0)
    model.bfr_config = {"policy": "swivel", "residual_scale": 0.3}
    assert isinstance(learned_policy(gym.make(ID), model), SwivelResidualPolicy)
