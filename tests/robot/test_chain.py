"""The compiled chain (bfr_gym.robot.chain) against pinocchio's model of each robot's MJCF."""

import numpy as np
import pytest

from bfr_gym.robot import ROBOT_NAMES, Kinematics
from bfr_gym.robot.catalog import load_robot
from bfr_gym.robot.chain import compiled_robot, forward_kinematics, tcp_jacobian

EQUIVALENCE = 1e-12


@pytest.mark.parametrize(
    ("name", "tool_length", "frame"),
    [(name, 0.12, "tcp") for name in ROBOT_NAMES]
    + [("lwr4plus", 0.0, "tcp"), ("lwr4plus", 0.4, "tcp"), ("panda", 0.12, "flange")],
)
def test_kinematics_match_pinocchio(name, tool_length, frame):
    kinematics = Kinematics(load_robot(name, tool_length), frame=frame)
    robot = compiled_robot(kinematics)
    rng = np.random.default_rng(1)
    for _ in range(100):
        q = rng.uniform(robot.lower_limits, robot.upper_limits)
        kinematics.update(q)
        p, rotation, joints, axes = forward_kinematics(q, robot.chain)
        np.testing.assert_allclose(p, kinematics.position(), atol=EQUIVALENCE, rtol=0)
        np.testing.assert_allclose(rotation, kinematics.rotation(), atol=EQUIVALENCE, rtol=0)
        np.testing.assert_allclose(tcp_jacobian(p, joints, axes), kinematics.jacobian(), atol=EQUIVALENCE, rtol=0)


def test_the_lwr4_chain_has_no_fixed_rotations():
    # Identity F_i keep its products exact: the rollouts recorded before other robots existed still replay.
    chain = compiled_robot(Kinematics()).chain
    np.testing.assert_array_equal(chain[:, 3:12], np.tile(np.eye(3).ravel(), (8, 1)))
