"""The generated MJCF: limits from the table, tool site, contacts, shipped asset in sync."""

import mujoco
import numpy as np
import pytest

from bfr_gym.errors import ConfigurationError
from bfr_gym.robot import ASSET_PATH, LWR4_JOINTS, lwr4_mjcf
from bfr_gym.robot.lwr4 import effort_limits, position_limits


def test_shipped_asset_is_the_generated_default():
    assert ASSET_PATH.read_text() == lwr4_mjcf(), "regenerate: ASSET_PATH.write_text(lwr4_mjcf())"


def test_model_limits_and_servos_equal_the_table():
    model = mujoco.MjModel.from_xml_string(lwr4_mjcf())
    lower, upper = position_limits()
    np.testing.assert_array_equal(model.jnt_range[:, 0], lower)
    np.testing.assert_array_equal(model.jnt_range[:, 1], upper)
    np.testing.assert_array_equal(model.actuator_forcerange[:, 1], effort_limits())
    assert [model.joint(i).name for i in range(model.njnt)] == [j.name for j in LWR4_JOINTS]
    assert model.opt.timestep == pytest.approx(0.001)


@pytest.mark.parametrize("tool_length", [0.0, 0.12, 0.5])
def test_tcp_site_sits_tool_length_beyond_flange(tool_length):
    model = mujoco.MjModel.from_xml_string(lwr4_mjcf(tool_length))
    data = mujoco.MjData(model)
    data.qpos[:] = np.random.default_rng(0).uniform(-1, 1, 7)
    mujoco.mj_kinematics(model, data)
    flange, tcp = data.site("flange"), data.site("tcp")
    np.testing.assert_allclose(tcp.xpos - flange.xpos, flange.xmat.reshape(3, 3)[:, 2] * tool_length, atol=1e-12)


def test_upright_arm_has_no_contacts_and_folded_arm_touches_floor():
    model = mujoco.MjModel.from_xml_string(lwr4_mjcf())
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert data.ncon == 0
    data.qpos[:] = [0, np.radians(115), 0, 0, 0, 0, 0]  # shoulder bent down: the arm hits the floor
    mujoco.mj_forward(model, data)
    floor = model.geom("floor").id
    assert any(floor in (c.geom1, c.geom2) for c in data.contact[: data.ncon])


@pytest.mark.parametrize("bad", [-0.01, 0.51, float("nan"), float("inf"), "long"])
def test_bad_tool_length_is_refused(bad):
    with pytest.raises(ConfigurationError, match=r"tool_length must be a finite number in \[0, 0.5\] m"):
        lwr4_mjcf(bad)
