"""Robots read from MJCF: limits from the file, pinocchio and MuJoCo agree, the chain agrees with pinocchio,
and files that are not one hinge chain to a tcp site are refused with a message saying why."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from bfr_gym.errors import ConfigurationError
from bfr_gym.robot import lwr4
from bfr_gym.robot.arm_model import ArmModel
from bfr_gym.robot.catalog import ROBOT_NAMES, asset_path, robot_mjcf
from bfr_gym.robot.iiwa14 import IIWA14
from bfr_gym.robot.panda import PANDA

TABLES = {"iiwa14": IIWA14, "panda": PANDA}


def _configurations(arm, count=30):
    return np.random.default_rng(7).uniform(arm.lower, arm.upper, size=(count, arm.n_joints))


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_limits_come_from_the_file(name):
    arm = ArmModel.from_file(asset_path(name))
    assert arm.n_joints == 7
    if name == "lwr4plus":
        lower, upper = lwr4.position_limits()
        speeds, efforts = lwr4.velocity_limits(), lwr4.effort_limits()
    else:
        rows = TABLES[name].joints
        lower, upper = np.array([r.lower for r in rows]), np.array([r.upper for r in rows])
        speeds, efforts = np.array([r.velocity_limit for r in rows]), np.array([r.effort_limit for r in rows])
    np.testing.assert_array_equal(arm.lower, lower)
    np.testing.assert_array_equal(arm.upper, upper)
    np.testing.assert_array_equal(arm.velocity_limits, speeds)
    np.testing.assert_array_equal(arm.effort_limits, efforts)
    model = arm.pinocchio_model()
    np.testing.assert_array_equal(model.lowerPositionLimit, lower)
    np.testing.assert_array_equal(model.velocityLimit, speeds)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_pinocchio_and_mujoco_agree_on_tcp_pose_and_jacobian(name):
    text = robot_mjcf(name, 0.2)
    arm = ArmModel.from_mjcf(text)
    model = arm.pinocchio_model()
    data, frame = model.createData(), model.getFrameId("tcp")
    mj_model = mujoco.MjModel.from_xml_string(text)
    mj_data, site = mujoco.MjData(mj_model), mj_model.site("tcp").id
    for q in _configurations(arm):
        mj_data.qpos[:] = q
        mujoco.mj_kinematics(mj_model, mj_data)
        mujoco.mj_comPos(mj_model, mj_data)
        linear, angular = np.zeros((3, 7)), np.zeros((3, 7))
        mujoco.mj_jacSite(mj_model, mj_data, linear, angular, site)
        jacobian = pin.computeFrameJacobian(model, data, q, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(data.oMf[frame].translation, mj_data.site_xpos[site], atol=1e-10)
        np.testing.assert_allclose(data.oMf[frame].rotation, mj_data.site_xmat[site].reshape(3, 3), atol=1e-10)
        np.testing.assert_allclose(jacobian, np.vstack([linear, angular]), atol=1e-10)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_chain_agrees_with_pinocchio(name):
    arm = ArmModel.from_mjcf(robot_mjcf(name, 0.1))
    model = arm.pinocchio_model()
    data, frame = model.createData(), model.getFrameId("tcp")
    for q in _configurations(arm):
        pin.framesForwardKinematics(model, data, q)
        pose = arm.tcp_pose(q)
        np.testing.assert_allclose(pose[:3, 3], data.oMf[frame].translation, atol=1e-12)
        np.testing.assert_allclose(pose[:3, :3], data.oMf[frame].rotation, atol=1e-12)


def test_arbitrary_axes_and_joint_anchors_are_read():
    """A hand-written file with tilted axes and off-centre joints: the chain still matches MuJoCo."""
    text = """<mujoco model="odd"><compiler autolimits="true"/>
      <custom><numeric name="velocity_limits" size="2" data="1 2"/></custom>
      <worldbody><body pos="0.1 0 0.2" quat="0.9 0.1 0.3 0"><joint name="j1" axis="1 1 0" pos="0 0.05 0"
        range="-1 1"/><geom size="0.02"/>
        <body pos="0 0.3 0"><joint name="j2" axis="0 0 1" pos="0.02 0 0" range="-2 0.5"/><geom size="0.02"/>
          <site name="tcp" pos="0.1 0.2 0.3" quat="0 1 0 0"/></body></body></worldbody></mujoco>"""
    arm = ArmModel.from_mjcf(text)
    mj_model = mujoco.MjModel.from_xml_string(text)
    mj_data = mujoco.MjData(mj_model)
    for q in ([0.3, -1.0], [-0.9, 0.4]):
        mj_data.qpos[:] = q
        mujoco.mj_kinematics(mj_model, mj_data)
        pose = arm.tcp_pose(q)
        np.testing.assert_allclose(pose[:3, 3], mj_data.site("tcp").xpos, atol=1e-12)
        np.testing.assert_allclose(pose[:3, :3], mj_data.site("tcp").xmat.reshape(3, 3), atol=1e-12)
    assert arm.name == "odd"
    np.testing.assert_array_equal(arm.effort_limits, [np.inf, np.inf])


_CHAIN = """<mujoco><compiler autolimits="true"/>{custom}<worldbody><body><joint name="j1" {joint} range="-1 1"/>
  <geom size="0.02"/>{site}</body>{extra}</worldbody></mujoco>"""
_SPEED = '<custom><numeric name="velocity_limits" size="1" data="1"/></custom>'


@pytest.mark.parametrize(
    ("parts", "message"),
    [
        ({"site": ""}, "no site named 'tcp'"),
        ({"custom": ""}, "velocity_limits"),
        ({"custom": _SPEED.replace('data="1"', 'data="-1"')}, "positive"),
        ({"joint": 'type="slide"'}, "only hinge"),
        ({"joint": 'range="0 0" limited="false"'}, "no range"),
        ({"extra": '<body pos="1 0 0"><freejoint/><geom size="0.1"/></body>'}, "one serial arm"),
    ],
)
def test_files_that_are_not_a_hinge_chain_are_refused(parts, message):
    fields = {"custom": _SPEED, "joint": 'type="hinge"', "site": '<site name="tcp"/>', "extra": "", **parts}
    text = _CHAIN.format(**fields)
    if "limited" in fields["joint"]:
        text = text.replace('range="-1 1"', "")
    with pytest.raises(ConfigurationError, match=message):
        ArmModel.from_mjcf(text)


def test_unreadable_file_and_bad_xml_are_refused(tmp_path):
    with pytest.raises(ConfigurationError, match="cannot read"):
        ArmModel.from_file(tmp_path / "missing.xml")
    with pytest.raises(ConfigurationError, match="MuJoCo cannot load"):
        ArmModel.from_mjcf("<mujoco><worldbody><body>")
