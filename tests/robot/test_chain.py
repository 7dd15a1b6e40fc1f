"""The compiled chain (bfr_gym.robot.chain) against pinocchio's model of the generated MJCF."""

import numpy as np
import pytest

from bfr_gym.robot import Kinematics
from bfr_gym.robot.chain import forward_kinematics, lwr4_chain, tcp_jacobian
from bfr_gym.robot.lwr4 import FLANGE_OFFSET, position_limits

EQUIVALENCE = 1e-12


def random_q(rng, fraction=1.0):
    lower, upper = position_limits()
    return rng.uniform(fraction * lower, fraction * upper)


@pytest.mark.parametrize("tool_length", [0.0, 0.12, 0.4])
def test_kinematics_match_pinocchio(tool_length):
    kinematics = Kinematics(tool_length)
    chain = lwr4_chain(FLANGE_OFFSET + tool_length)
    rng = np.random.default_rng(1)
    for _ in range(100):
        q = random_q(rng)
        kinematics.update(q)
        p, rotation, joints, axes = forward_kinematics(q, chain)
        np.testing.assert_allclose(p, kinematics.position(), atol=EQUIVALENCE, rtol=0)
        np.testing.assert_allclose(rotation, kinematics.rotation(), atol=EQUIVALENCE, rtol=0)
        np.testing.assert_allclose(tcp_jacobian(p, joints, axes), kinematics.jacobian(), atol=EQUIVALENCE, rtol=0)
