"""The lookahead policy: solves a training task that eq. 13 fails, moves the predicted margin uphill,
repeats itself, and refuses an env that is not bfr_gym's."""

import gymnasium as gym
import numpy as np
import pytest

import bfr_gym  # noqa: F401
from agents.evaluation.rollouts import run_episode
from agents.policies.baselines import JointLimitAvoidancePolicy
from agents.policies.lookahead import LookaheadBatch, LookaheadPolicy
from agents.policies.lookahead_config import FREE_AXES, LookaheadConfig
from bfr_gym.envs.observation import SLICES, joint_positions
from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.chain import forward_kinematics, tcp_jacobian

#: A training-range task (agents.common.seeds) that eq. 13 fails at a joint limit and the lookahead policy finishes.
RESCUED_SEED = 0


@pytest.fixture(scope="module")
def env():
    environment = gym.make("bfr_gym/RandomLine-v3")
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
    q = joint_positions(obs, policy.lower, policy.upper)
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
    fresh = gym.make("bfr_gym/RandomLine-v3")
    policy = LookaheadPolicy(fresh)
    with pytest.raises(gym.error.ResetNeeded):
        policy.predict(np.zeros(62, dtype=np.float32))
    obs, _ = fresh.reset(seed=0)
    with pytest.raises(ValueError, match="one observation"):
        policy.predict(np.stack([obs, obs]))


def test_the_batch_gives_each_env_what_its_own_policy_gives():
    """Sub-envs at different tasks and times (near the end too, where horizons coincide), in one compiled call."""
    envs = [gym.make("bfr_gym/RandomLine-v3") for _ in range(4)]
    observations = []
    for seed, (env, steps) in enumerate(zip(envs, (0, 3, 10, 80), strict=True)):
        policy = LookaheadPolicy(env)
        obs, _ = env.reset(seed=seed)
        for _ in range(steps):
            obs, *_ = env.step(policy.predict(obs)[0])
        observations.append(obs)
    found = LookaheadBatch(envs[0]).analyse(np.stack(observations), [env.unwrapped.task for env in envs])
    assert found.counts.min() < found.counts.max()  # some env is within 4 s of its path's end
    for i, (env, obs) in enumerate(zip(envs, observations, strict=True)):
        single = LookaheadPolicy(env).analyse(obs)
        np.testing.assert_array_equal(found.action[i], single.action)
        np.testing.assert_array_equal(found.margins[i, : found.counts[i]], single.margins)
        np.testing.assert_array_equal(
            found.margins[i, found.counts[i] :], single.margins[-1:].repeat(5 - found.counts[i], 0)
        )
        assert found.slope[i] == single.slope
        np.testing.assert_array_equal(found.direction[i], single.direction)
        np.testing.assert_array_equal(found.goal[i], env.unwrapped.task.timing.target(1e9)[1])
        env.close()


def test_the_batch_refuses_the_free_axes_rule_and_mismatched_rows(env):
    with pytest.raises(ConfigurationError, match="one-dimensional"):
        LookaheadBatch(env, FREE_AXES)
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="one observation row per task"):
        LookaheadBatch(env).analyse(np.stack([obs, obs]), [env.unwrapped.task])


def test_too_many_horizons_are_refused_at_the_config():
    with pytest.raises(ConfigurationError, match="1 to 18 horizons"):
        LookaheadConfig(horizons=tuple(float(h) for h in range(1, 20)))
    with pytest.raises(ConfigurationError, match="1 to 18 horizons"):
        LookaheadConfig(horizons=())


# -- free axes (LookaheadConfig.free_axes): the null space of the constrained rows -------------------------

#: Training-range tasks: free axes ('y', 'z', 'rx', 'rz'), and none.
FREE_SEED, NO_FREE_SEED = 1, 15
FREE = LookaheadConfig(free_axes=True, keep_gain=5.0, keep_fraction=0.5, keep_horizon=1.0, bound_fraction=0.5)


def _stepped(env, policy, seed, steps):
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        obs, *_ = env.step(policy.predict(obs)[0])
    q = joint_positions(obs, policy.lower, policy.upper)
    return obs, q, float(obs[SLICES["progress"]][0]) * env.unwrapped.task.timing.duration


def test_free_axes_steer_in_the_null_space_of_the_constrained_rows_only(env):
    policy = LookaheadPolicy(env, FREE)
    obs, q, now = _stepped(env, policy, FREE_SEED, 20)
    basis, free_rows = policy.free_directions(q, now)
    assert basis.shape == (5, 7) and free_rows.shape == (4, 7)  # 2 constrained rows (x, ry), 4 free
    np.testing.assert_allclose(basis @ basis.T, np.eye(5), atol=1e-12)
    region = env.unwrapped.task.region
    analysis = policy.analyse(obs)
    added = policy.config.gain * analysis.slope * analysis.direction + policy.keep_in(q, now, basis, free_rows)
    assert np.linalg.norm(added) > 1e-3  # it acts here
    p, _, joint_positions, joint_axes = forward_kinematics(q, policy.chain)
    world, frame = tcp_jacobian(p, joint_positions, joint_axes), region.frame(0.0)
    rows = np.vstack([frame.T @ world[:3], frame.T @ world[3:]])
    np.testing.assert_allclose(rows[~region.mask] @ added, 0.0, atol=1e-9 * float(np.linalg.norm(added)))
    assert np.linalg.norm(rows[region.mask] @ analysis.direction) > 1e-2  # it moves the tool in free axes
    step = 0.01 * analysis.direction  # and uphill on the margin predicted with the deviation held
    assert policy.soft_minimum(policy.held_margins(q + step, now)) > policy.soft_minimum(policy.held_margins(q, now))


def test_the_held_deviation_is_the_one_the_env_reports(env):
    policy = LookaheadPolicy(env, FREE)
    obs, _ = env.reset(seed=FREE_SEED)
    for _ in range(20):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
    q = np.array(env.unwrapped.data.qpos)
    np.testing.assert_allclose(policy.deviation(q, info["time"]), info["deviation"], atol=1e-9)


def test_without_free_axes_the_free_axes_rule_is_the_one_dimensional_one(env):
    first = run_episode(env, LookaheadPolicy(env), NO_FREE_SEED, record=True)
    second = run_episode(env, LookaheadPolicy(env, FREE), NO_FREE_SEED, record=True)
    assert first.free_axes == () and first.trajectory is not None and second.trajectory is not None
    np.testing.assert_array_equal(first.trajectory.q, second.trajectory.q)


#: A training-range task (free x, rx, rz; in agents/policies/lookahead_failures.json) that the 1-D lookahead
#: fails at a joint limit and the free-axes rule finishes.
FREE_RESCUED_SEED = 7


def test_steering_the_free_rotations_solves_a_task_the_one_dimensional_rule_fails(env):
    one_dimensional = run_episode(env, LookaheadPolicy(env), FREE_RESCUED_SEED)
    assert not one_dimensional.success and "limit" in one_dimensional.end_reason
    free = run_episode(env, LookaheadPolicy(env, FREE_AXES), FREE_RESCUED_SEED)
    assert free.success and free.violations == 0
