"""ArmReach: the reach tests the sampler and the planner read off each robot's chain."""

import numpy as np
import pytest

from bfr_gym.robot import ROBOT_NAMES, Kinematics
from bfr_gym.robot.catalog import load_robot
from bfr_gym.robot.reach import ArmReach


def test_the_lwr4_numbers_are_its_geometry():
    reach = ArmReach.of(load_robot("lwr4plus"))
    np.testing.assert_allclose(reach.shoulder, [0.0, 0.0, 0.3105], atol=1e-15)
    np.testing.assert_allclose(reach.wrist_in_tcp, [0.0, 0.0, -(0.078 + 0.12)], atol=1e-15)
    elbow = np.sqrt(0.4**2 + 0.39**2 - 2 * 0.4 * 0.39 * np.cos(np.radians(60.0)))  # |q4| at 120 deg
    assert reach.elbow_reach == pytest.approx((elbow, 0.79), abs=1e-12)
    assert reach.wrist_range == (0.40, 0.78) and reach.exact
    assert reach.tcp_reach == pytest.approx(0.79 + 0.198)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_reachable_poses_pass_the_wrist_test(name):
    arm = load_robot(name)
    reach, kinematics = ArmReach.of(arm), Kinematics(arm)
    rng = np.random.default_rng(3)
    inside = 0
    for q in rng.uniform(arm.lower, arm.upper, size=(200, 7)):
        position, rotation = kinematics.pose_at(q)
        assert np.linalg.norm(position - reach.shoulder) <= reach.tcp_reach + 1e-9
        distance = np.linalg.norm(reach.wrist_centre(position, rotation) - reach.shoulder)
        if reach.exact:  # the test is necessary: no reachable pose lies outside the elbow's reach
            assert reach.elbow_reach[0] - 1e-9 <= distance <= reach.elbow_reach[1] + 1e-9
        inside += reach.wrist_reachable(position, rotation)
    assert inside > 100


def test_an_offset_wrist_is_not_called_exact():
    assert not ArmReach.of(load_robot("panda")).exact
    assert ArmReach.of(load_robot("iiwa14")).exact
