"""agents/policies/lookahead_kernel.py: the soft minimum is numpy's to the bit, the null vector spans the Jacobian's
null space, and the batch gives each env what the single call gives."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from agents.policies.lookahead_kernel import (
    MAX_TERMS,
    joint_margins,
    null_vector,
    slope_batch,
    slope_into,
    soft_minimum,
)
from bfr_gym.core.rotations import quat_from_matrix
from bfr_gym.robot.catalog import load_robot
from bfr_gym.robot.chain import compiled_robot, forward_kinematics, tcp_jacobian
from bfr_gym.robot.kinematics import Kinematics

margins = arrays(np.float64, st.tuples(st.integers(1, MAX_TERMS // 7), st.just(7)), elements=st.floats(-0.5, 1.0))


@settings(max_examples=200, deadline=None)
@given(margins, st.sampled_from([0.02, 0.05, 0.2]))
def test_soft_minimum_is_numpys_formula_to_the_bit(values, temperature):
    expected = float(-temperature * np.log(np.sum(np.exp(-values / temperature))))
    assert soft_minimum(values, temperature) == expected
    assert soft_minimum(values, temperature) <= values.min() + 1e-12


def test_joint_margins_are_one_at_mid_range_and_zero_at_a_limit():
    lower, upper = np.full(7, -2.0), np.full(7, 2.0)
    configurations = np.array([np.zeros(7), np.full(7, 2.0), np.full(7, -3.0)])
    np.testing.assert_allclose(joint_margins(configurations, lower, upper), [[1.0] * 7, [0.0] * 7, [-0.5] * 7])


def test_null_vector_is_a_unit_vector_the_jacobian_maps_to_zero():
    chain = compiled_robot(Kinematics(load_robot())).chain
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, 7)
        p, _, joint_positions, joint_axes = forward_kinematics(q, chain)
        n = null_vector(q, chain)
        assert abs(np.linalg.norm(n) - 1.0) < 1e-12
        np.testing.assert_allclose(tcp_jacobian(p, joint_positions, joint_axes) @ n, 0.0, atol=1e-12)


def test_the_batch_gives_each_env_the_single_calls_numbers():
    robot = load_robot()
    chain = compiled_robot(Kinematics(robot)).chain
    rng = np.random.default_rng(4)
    n, h = 4, 5
    q = rng.uniform(-1.0, 1.0, (n, 7))
    positions, quats = np.zeros((n, h, 3)), np.zeros((n, h, 4))
    counts = np.array([5, 3, 1, 2])
    for i in range(n):  # poses the arm reaches a little further on, so that each prediction converges
        for r in range(h):
            p, rotation, _, _ = forward_kinematics(q[i] + 0.05 * (r + 1), chain)
            positions[i, r], quats[i, r] = p, quat_from_matrix(rotation)
    margins, directions, slopes = np.zeros((n, h, 7)), np.zeros((n, 7)), np.zeros(n)
    args = (robot.lower, robot.upper)
    slope_batch(q, chain, *args, positions, quats, counts, 0.02, 8, 0.05, margins, directions, slopes)
    for i in range(n):
        k = counts[i]
        single_margins, single_direction = np.zeros((k, 7)), np.zeros(7)
        slope = slope_into(
            q[i], chain, *args, positions[i, :k], quats[i, :k], 0.02, 8, 0.05, single_margins, single_direction
        )
        assert slopes[i] == slope
        np.testing.assert_array_equal(margins[i, :k], single_margins)
        np.testing.assert_array_equal(directions[i], single_direction)
        assert not margins[i, k:].any()  # rows past the count are left alone
