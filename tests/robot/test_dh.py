"""DH-generated arms: the MJCF's TCP equals the published DH product formula, contacts, shipped assets."""

import math

import mujoco
import numpy as np
import pytest

from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.catalog import ROBOT_NAMES, asset_path, robot_mjcf
from bfr_gym.robot.dh import DHArm, arm_mjcf
from bfr_gym.robot.iiwa14 import IIWA14
from bfr_gym.robot.panda import PANDA

ARMS = {"iiwa14": IIWA14, "panda": PANDA}


def _rz(q):
    c, s = math.cos(q), math.sin(q)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _t(x=0.0, z=0.0):
    m = np.eye(4)
    m[0, 3], m[2, 3] = x, z
    return m


def dh_oracle(arm: DHArm, q, tool_length):
    """The textbook product: standard Rz(q) Tz(d) Tx(a) Rx(alpha), modified Rx(alpha) Tx(a) Rz(q) Tz(d)."""
    pose = _t(z=arm.base_height)
    for row, angle in zip(arm.joints, q, strict=True):
        if arm.convention == "standard":
            pose = pose @ _rz(angle) @ _t(z=row.d) @ _t(x=row.a) @ _rx(row.alpha)
        else:
            pose = pose @ _rx(row.alpha) @ _t(x=row.a) @ _rz(angle) @ _t(z=row.d)
    return pose @ _t(z=arm.flange_offset + tool_length)


@pytest.mark.parametrize("name", sorted(ARMS))
@pytest.mark.parametrize("tool_length", [0.0, 0.12])
def test_mjcf_tcp_is_the_dh_product(name, tool_length):
    arm = ARMS[name]
    model = mujoco.MjModel.from_xml_string(arm_mjcf(arm, tool_length))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        expected = dh_oracle(arm, q, tool_length)
        np.testing.assert_allclose(data.site("tcp").xpos, expected[:3, 3], atol=1e-12)
        np.testing.assert_allclose(data.site("tcp").xmat.reshape(3, 3), expected[:3, :3], atol=1e-12)


def test_published_zero_poses():
    """iiwa14 upright: d1 + d3 + d5 + d7 = 1.306 m to the flange; Panda at Franka's home pose: flange at
    (0.307, 0, 0.590) m pointing down (Franka's documentation)."""
    model = mujoco.MjModel.from_xml_string(arm_mjcf(IIWA14, 0.0))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    np.testing.assert_allclose(data.site("flange").xpos, [0, 0, 1.306], atol=1e-12)
    model = mujoco.MjModel.from_xml_string(arm_mjcf(PANDA, 0.0))
    data = mujoco.MjData(model)
    data.qpos[:] = [0, -math.pi / 4, 0, -3 * math.pi / 4, 0, math.pi / 2, math.pi / 4]
    mujoco.mj_kinematics(model, data)
    np.testing.assert_allclose(data.site("flange").xpos, [0.3069, 0, 0.5903], atol=1e-3)
    np.testing.assert_allclose(data.site("flange").xmat.reshape(3, 3)[:, 2], [0, 0, -1], atol=1e-12)


@pytest.mark.parametrize("name", sorted(ARMS))
def test_limits_and_servos_are_the_table(name):
    arm = ARMS[name]
    model = mujoco.MjModel.from_xml_string(arm_mjcf(arm, 0.12))
    np.testing.assert_array_equal(model.jnt_range[:, 0], [j.lower for j in arm.joints])
    np.testing.assert_array_equal(model.jnt_range[:, 1], [j.upper for j in arm.joints])
    np.testing.assert_array_equal(model.actuator_forcerange[:, 1], [j.effort_limit for j in arm.joints])
    np.testing.assert_array_equal(model.numeric("velocity_limits").data, [j.velocity_limit for j in arm.joints])


@pytest.mark.parametrize(
    ("name", "home"),
    [("iiwa14", [0, 0.5, 0, -1.2, 0, 0.8, 0]), ("panda", [0, -math.pi / 4, 0, -3 * math.pi / 4, 0, math.pi / 2, 0])],
)
def test_home_pose_is_free_of_contacts_and_some_poses_touch_the_floor(name, home):
    model = mujoco.MjModel.from_xml_string(arm_mjcf(ARMS[name], 0.12))
    data = mujoco.MjData(model)
    data.qpos[:] = home
    mujoco.mj_forward(model, data)
    assert data.ncon == 0
    floor, touching = model.geom("floor").id, 0
    for q in np.random.default_rng(0).uniform(model.jnt_range[:, 0], model.jnt_range[:, 1], size=(100, 7)):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        touching += any(floor in (c.geom1, c.geom2) for c in data.contact[: data.ncon])
    assert 5 <= touching <= 60  # contacts are detected, and most poses are free


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_shipped_assets_are_the_generated_models(name):
    assert asset_path(name).read_text() == robot_mjcf(name), "regenerate with asset_path(name).write_text(...)"


@pytest.mark.parametrize("bad", [-0.1, 0.6, math.nan, "0.1"])
def test_bad_tool_length_is_refused(bad):
    with pytest.raises(ConfigurationError, match="tool_length"):
        arm_mjcf(IIWA14, bad)


def test_unknown_robot_is_refused_with_the_accepted_names():
    with pytest.raises(ConfigurationError, match="iiwa14"):
        robot_mjcf("ur5")


def test_inconsistent_table_is_refused():
    with pytest.raises(ConfigurationError, match="entries"):
        DHArm(**{**IIWA14.__dict__, "link_radius": (0.1,)})
