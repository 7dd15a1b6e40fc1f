"""pinocchio kinematics against MuJoCo, finite differences and the standard-DH chain."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from bfr_gym.errors import BfrGymError, ConfigurationError, InputError
from bfr_gym.robot import Kinematics, lwr4_mjcf
from bfr_gym.robot.catalog import load_robot
from bfr_gym.robot.lwr4 import DH_ALPHA, DH_D, position_limits, velocity_limits

TOOL_LENGTHS = (0.0, 0.12, 0.31)


def random_configurations(count: int, seed: int) -> np.ndarray:
    lower, upper = position_limits()
    return np.random.default_rng(seed).uniform(lower, upper, size=(count, 7))


@pytest.mark.parametrize("tool_length", TOOL_LENGTHS)
def test_pinocchio_matches_mujoco_site_and_jacobian(tool_length):
    kin = Kinematics(load_robot("lwr4plus", tool_length))
    model = mujoco.MjModel.from_xml_string(lwr4_mjcf(tool_length))
    data = mujoco.MjData(model)
    site = model.site("tcp").id
    jac_pos, jac_rot = np.zeros((3, 7)), np.zeros((3, 7))
    for q in random_configurations(100, seed=int(tool_length * 100)):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, jac_pos, jac_rot, site)
        kin.update(q)
        np.testing.assert_allclose(kin.position(), data.site_xpos[site], atol=1e-10, rtol=0)
        np.testing.assert_allclose(kin.rotation(), data.site_xmat[site].reshape(3, 3), atol=1e-10, rtol=0)
        np.testing.assert_allclose(kin.jacobian(), np.vstack([jac_pos, jac_rot]), atol=1e-10, rtol=0)


def test_jacobian_matches_finite_differences():
    kin = Kinematics()
    step = 1e-6
    for q in random_configurations(20, seed=1):
        kin.update(q)
        jacobian, position, rotation = kin.jacobian(), kin.position(), kin.rotation()
        numeric = np.zeros((6, 7))
        for i in range(7):
            dq = np.zeros(7)
            dq[i] = step
            kin.update(q + dq)
            numeric[:3, i] = (kin.position() - position) / step
            numeric[3:, i] = pin.log3(kin.rotation() @ rotation.T) / step
        np.testing.assert_allclose(jacobian, numeric, atol=2e-6, rtol=0)


def dh_flange_pose(q: np.ndarray) -> np.ndarray:
    """Standard DH: T_i = Rz(theta_i) Tz(d_i) Tx(a_i = 0) Rx(alpha_i)."""
    transform = np.eye(4)
    for theta, d, alpha in zip(q, DH_D, DH_ALPHA, strict=True):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        link = np.array([[ct, -st * ca, st * sa, 0], [st, ct * ca, -ct * sa, 0], [0, sa, ca, d], [0, 0, 0, 1]])
        transform = transform @ link
    return transform


def test_flange_pose_matches_standard_dh_chain():
    kin = Kinematics(frame="flange")
    for q in random_configurations(100, seed=2):
        kin.update(q)
        expected = dh_flange_pose(q)
        np.testing.assert_allclose(kin.position(), expected[:3, 3], atol=1e-12, rtol=0)
        np.testing.assert_allclose(kin.rotation(), expected[:3, :3], atol=1e-12, rtol=0)


def test_limits_come_from_the_table():
    kin = Kinematics()
    lower, upper = kin.position_limits()
    table_lower, table_upper = position_limits()
    np.testing.assert_array_equal(lower, table_lower)
    np.testing.assert_array_equal(upper, table_upper)
    np.testing.assert_array_equal(kin.velocity_limits(), velocity_limits())
    np.testing.assert_allclose(np.degrees(upper), [170, 120, 170, 120, 170, 120, 170])
    np.testing.assert_allclose(np.degrees(kin.velocity_limits()), [110, 110, 128, 128, 204, 184, 184])


def test_quaternion_is_wxyz_with_nonnegative_w():
    kin = Kinematics()
    kin.update(np.zeros(7))
    np.testing.assert_allclose(kin.quaternion(), [1, 0, 0, 0], atol=1e-15)
    for q in random_configurations(20, seed=3):
        kin.update(q)
        w, x, y, z = kin.quaternion()
        assert w >= 0
        expected = pin.Quaternion(w, x, y, z).toRotationMatrix()
        np.testing.assert_allclose(kin.rotation(), expected, atol=1e-12)


@pytest.mark.parametrize(
    ("q", "message"),
    [
        (np.zeros(6), r"shape \(7,\)"),
        (np.zeros((7, 1)), r"shape \(7,\)"),
        (np.array([0, 0, np.nan, 0, 0, 0, 0]), r"finite; entries \[2\]"),
        (np.array([np.inf, 0, 0, 0, 0, 0, 0]), r"finite; entries \[0\]"),
        ("seven", "numeric array"),
    ],
)
def test_bad_configuration_is_refused(q, message):
    kin = Kinematics()
    with pytest.raises(InputError, match=message):
        kin.update(q)


def test_unknown_frame_lists_accepted_names():
    with pytest.raises(ConfigurationError, match=r"'wrist'.*\('tcp', 'flange'\)"):
        Kinematics(frame="wrist")


def test_errors_are_value_errors():
    assert issubclass(BfrGymError, ValueError)
