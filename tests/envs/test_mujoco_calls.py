"""bfr_gym.envs.mujoco_calls: MuJoCo's C functions from compiled code, and the contact count sensor."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import bfr_gym  # noqa: F401  (registers the ids)
from bfr_gym.envs.mujoco_calls import (
    CONTACT_SENSOR,
    add_contact_count,
    c_functions,
    contact_count_index,
    geometry_calls,
)
from bfr_gym.errors import ConfigurationError


@pytest.mark.parametrize("env_id", ["bfr_gym/RandomLine-v3", "bfr_gym/ObstacleLine-v3"])
def test_the_contact_count_is_mujocos_number_of_contacts(env_id):
    """At random configurations, self-collisions, the floor and obstacles included, the sensor reads ``ncon``."""
    env = gym.make(env_id).unwrapped
    env.reset(seed=5)
    model, data, index = env.model, mujoco.MjData(env.model), contact_count_index(env.model)
    rng = np.random.default_rng(0)
    counts = []
    for _ in range(300):
        data.qpos[:] = rng.uniform(env.lower_limits, env.upper_limits)
        mujoco.mj_forward(model, data)
        assert data.sensordata[index] == data.ncon
        counts.append(data.ncon)
    assert min(counts) == 0 and len(set(counts)) >= 3  # free poses and poses with several contacts were seen


def test_the_c_functions_act_as_the_bindings():
    """mj_step, mj_forward and mj_inverse through ctypes give the bindings' results bit for bit."""
    env = gym.make("bfr_gym/RandomLine-v3", plant="dynamic").unwrapped
    env.reset(seed=2)
    model, (mj_step, mj_forward, mj_inverse) = env.model, c_functions()
    ours, theirs = mujoco.MjData(model), mujoco.MjData(model)
    for data in (ours, theirs):
        data.qpos[:], data.qvel[:], data.ctrl[:] = env.data.qpos + 0.1, 0.3, env.data.qpos
    for _ in range(5):
        mj_step(model._address, ours._address)
        mujoco.mj_step(model, theirs)
    mj_forward(model._address, ours._address)
    mujoco.mj_forward(model, theirs)
    np.testing.assert_array_equal(ours.qpos, theirs.qpos)
    np.testing.assert_array_equal(ours.site_xpos, theirs.site_xpos)
    ours.qacc[:] = theirs.qacc[:] = 1.0
    mj_inverse(model._address, ours._address)
    mujoco.mj_inverse(model, theirs)
    np.testing.assert_array_equal(ours.qfrc_inverse, theirs.qfrc_inverse)


def test_a_model_without_the_sensor_is_refused_by_name():
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(size=[0.1, 0.0, 0.0])
    with pytest.raises(ConfigurationError, match=CONTACT_SENSOR):
        contact_count_index(spec.compile())
    add_contact_count(spec)
    assert contact_count_index(spec.compile()) == 0


def test_the_dynamic_plant_asks_for_the_contact_count():
    from bfr_gym.envs.plant import DynamicPlant
    from bfr_gym.robot.mjcf import lwr4_mjcf

    model = mujoco.MjModel.from_xml_string(lwr4_mjcf())
    with pytest.raises(ConfigurationError, match="add_contact_count"):
        DynamicPlant(model, mujoco.MjData(model), np.ones(7))


def test_the_geometry_calls_act_as_the_bindings():
    """mj_kinematics, mj_collision, mj_sensorPos (the contact count), mj_geomDistance and mju_quat2Mat through ctypes
    give the bindings' results bit for bit."""
    env = gym.make("bfr_gym/ObstacleLine-v3").unwrapped
    env.reset(seed=1)
    model, calls, index = env.model, geometry_calls(), contact_count_index(env.model)
    ours, theirs = mujoco.MjData(model), mujoco.MjData(model)
    rng = np.random.default_rng(3)
    fromto, expected_fromto = np.zeros(6), np.zeros(6)
    for _ in range(50):
        ours.qpos[:] = theirs.qpos[:] = rng.uniform(env.lower_limits, env.upper_limits)
        calls.kinematics(model._address, ours._address)
        calls.collision(model._address, ours._address)
        calls.sensor_pos(model._address, ours._address)
        mujoco.mj_kinematics(model, theirs)
        mujoco.mj_collision(model, theirs)
        np.testing.assert_array_equal(ours.geom_xpos, theirs.geom_xpos)
        assert ours.sensordata[index] == theirs.ncon
        g1, g2 = int(env.world.arm_geoms[-1]), int(env.world.slots[0])
        ours_distance = calls.geom_distance(model._address, ours._address, g1, g2, 0.3, fromto.ctypes.data)
        assert ours_distance == mujoco.mj_geomDistance(model, theirs, g1, g2, 0.3, expected_fromto)
        np.testing.assert_array_equal(fromto, expected_fromto)
    quat, matrix, expected = rng.normal(size=4), np.zeros(9), np.zeros(9)
    quat /= np.linalg.norm(quat)
    calls.quat_to_matrix(matrix.ctypes.data, quat.ctypes.data)
    mujoco.mju_quat2Mat(expected, quat)
    np.testing.assert_array_equal(matrix, expected)
