"""The lookahead policy: solves a training task that eq. 13 fails, moves the predicted margin uphill,
repeats itself, and refuses an env that is not bfr_gym's."""

import gymnasium as gym
import numpy as np
import pytest

import bfr_gym  # noqa: F401
from agents.baselines import JointLimitAvoidancePolicy
from agents.evaluation import run_episode
from agents.lookahead import LookaheadPolicy
from bfr_gym.envs.observation import SLICES

#: A training-range task (agents.seeds) that eq. 13 fails at a joint limit and the lookahead policy finishes.
RESCUED_SEED = 244


@pytest.fixture(scope="module")
def env():
    environment = gym.make("bfr_gym/RandomLine-v1")
    yield environment
    environment.close()


def test_it_solves_a_task_that_eq13_fails(env):
    baseline = run_episode(env, JointLimitAvoidancePolicy.for_env(env), RESCUED_SEED)
    assert not baseline.success and "limit" in baseline.end_reason
    lookahead = run_episode(env, LookaheadPolicy(env), RESCUED_SEED)
    assert lookahead.success and lookahead.violations == 0


def test_the_added_self_motion_raises_the_predicted_margin(env):
    policy = LookaheadPolicy(env)
    obs, _ = env.reset(seed=RESCUED_SEED)
    eq13 = JointLimitAvoidancePolicy.for_env(env)
    for _ in range(20):
        obs, *_ = env.step(eq13.predict(obs)[0])
    q = obs[SLICES["joint_position"]].astype(float) * policy.upper
    now = float(obs[SLICES["progress"]][0]) * env.unwrapped.task.timing.duration
    added = policy.predict(obs)[0] - eq13.predict(obs)[0]
    direction = policy.null_vector(q)
    assert np.linalg.norm(added) > 1e-3  # it acts here
    step = 0.01 * np.sign(added @ direction) * direction
    assert policy.predicted_margin(q + step, now) > policy.predicted_margin(q, now)


def test_the_same_task_gives_the_same_actions(env):
    first = run_episode(env, LookaheadPolicy(env), 5, record=True)
    second = run_episode(env, LookaheadPolicy(env), 5, record=True)
    assert first.trajectory is not None and second.trajectory is not None
    np.testing.assert_array_equal(first.trajectory.q, second.trajectory.q)


def test_an_env_that_is_not_bfr_gyms_is_refused():
    with pytest.raises(TypeError, match="bfr_gym env"):
        LookaheadPolicy(gym.make("CartPole-v1"))


def test_a_batch_or_an_env_not_reset_is_refused():
    fresh = gym.make("bfr_gym/RandomLine-v1")
    policy = LookaheadPolicy(fresh)
    with pytest.raises(gym.error.ResetNeeded):
        policy.predict(np.zeros(62, dtype=np.float32))
    obs, _ = fresh.reset(seed=0)
    with pytest.raises(ValueError, match="one observation"):
        policy.predict(np.stack([obs, obs]))
