"""The plants: the dynamic one keeps the simulated joints within the robot's limits; both save and load."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import bfr_gym
from bfr_gym.envs.plant import DynamicPlant
from bfr_gym.robot.mjcf import lwr4_mjcf


@pytest.mark.parametrize("env_id", bfr_gym.ENV_IDS)
def test_dynamic_plant_never_exceeds_joint_speed_or_position_limits_under_bang_bang(env_id):
    """Alternating full-speed self-motion once drove real joint speeds to 2x their limits."""
    env = gym.make(env_id, plant="dynamic")
    robot = env.unwrapped
    rng = np.random.default_rng(0)
    fastest = 0.0
    for seed in range(4):  # RandomPath's first two tasks are gentler
        if seed >= 2 and fastest > 0.99:
            break
        env.reset(seed=seed)
        sign = rng.choice([-1.0, 1.0], 7)
        for _ in range(150):
            sign = -sign
            *_, terminated, truncated, _ = env.step(sign.astype(np.float32))
            q, qdot = robot.data.qpos, robot.data.qvel
            assert np.all(np.abs(qdot) <= robot.velocity_limits)
            assert np.all(q >= robot.lower_limits) and np.all(q <= robot.upper_limits)
            fastest = max(fastest, float((np.abs(qdot) / robot.velocity_limits).max()))
            if terminated or truncated:
                break
    assert fastest > 0.99  # the attack does drive a joint to its speed limit


def test_dynamic_plant_stops_a_joint_at_its_end_stop():
    model = mujoco.MjModel.from_xml_string(lwr4_mjcf())
    data = mujoco.MjData(model)
    limits = np.radians([110, 110, 128, 128, 204, 184, 184])
    plant = DynamicPlant(model, data, limits)
    q = np.zeros(7)
    q[6] = model.jnt_range[6, 1] - 1e-3  # a7 just inside its upper limit
    plant.reset(q)
    push = np.zeros(7)
    push[6] = limits[6]
    for _ in range(20):  # the command runs past the stop; the joint must not
        plant.apply(push, 0.002)
        assert data.qpos[6] <= model.jnt_range[6, 1]
        assert abs(data.qvel[6]) <= limits[6]
    assert data.qpos[6] == pytest.approx(model.jnt_range[6, 1])


@pytest.mark.parametrize("plant", ["kinematic", "dynamic"])
def test_snapshot_and_restore_give_the_same_future(plant):
    env = gym.make("bfr_gym/RandomLine-v2", plant=plant).unwrapped
    env.reset(seed=4)
    actions = np.random.default_rng(1).uniform(-1, 1, size=(4, 7)).astype(np.float32)
    env.step(actions[0])
    snapshot = env.snapshot()
    first = [env.step(a) for a in actions[1:]]
    env.restore(snapshot)
    second = [env.step(a) for a in actions[1:]]
    for (obs_a, reward_a, *_), (obs_b, reward_b, *_) in zip(first, second, strict=True):
        np.testing.assert_array_equal(obs_a, obs_b)
        assert reward_a == reward_b


def test_restore_refuses_a_snapshot_of_another_episode():
    env = gym.make("bfr_gym/RandomLine-v2").unwrapped
    env.reset(seed=4)
    snapshot = env.snapshot()
    env.reset(seed=5)
    with pytest.raises(bfr_gym.InputError, match="snapshot of the current episode"):
        env.restore(snapshot)


@pytest.mark.parametrize("env_id", ["bfr_gym/LineTracking-v1", "bfr_gym/RandomLine-v2"])
def test_the_stepwise_kinematic_loop_equals_the_compiled_one(env_id):
    envs = [gym.make(env_id, controller_implementation=name) for name in ("auto", "reference")]
    assert envs[0].unwrapped.controller is None
    rng = np.random.default_rng(4)
    observations = [env.reset(seed=7)[0] for env in envs]
    for _ in range(40):
        action = rng.uniform(-1, 1, 7).astype(np.float32)
        results = [env.step(action) for env in envs]
        (obs_a, reward_a, term_a, trunc_a, info_a), (obs_b, reward_b, term_b, trunc_b, info_b) = results
        np.testing.assert_allclose(obs_a, obs_b, atol=1e-6)
        assert reward_a == pytest.approx(reward_b, abs=1e-9)
        assert (term_a, trunc_a) == (term_b, trunc_b)
        np.testing.assert_allclose(info_a["deviation"], info_b["deviation"], atol=1e-9)
        if term_a or trunc_a:
            break
    del observations
