"""Inverse kinematics: random reachable poses, the joint limits, unreachable poses; both implementations."""

import numpy as np
import pinocchio as pin
import pytest

from bfr_gym.core.linalg import SINGULAR_VALUE_THRESHOLD
from bfr_gym.core.rotations import quat_from_matrix
from bfr_gym.errors import ConfigurationError
from bfr_gym.robot import Kinematics
from bfr_gym.robot.catalog import load_robot
from bfr_gym.robot.ik import follow_poses, rotation_error, solve_ik, solve_ik_from_any
from bfr_gym.robot.lwr4 import position_limits

LOWER, UPPER = position_limits()
FAST = pytest.mark.parametrize("fast_path", [True, False], ids=["fast", "reference"])


def pose_error(kin: Kinematics, q: np.ndarray, position: np.ndarray, rotation: np.ndarray) -> float:
    kin.update(q)
    return float(np.linalg.norm(np.concatenate([position - kin.position(), pin.log3(rotation @ kin.rotation().T)])))


@FAST
@pytest.mark.parametrize("tool_length", [0.0, 0.12])
def test_random_reachable_poses_are_solved_within_the_limits(fast_path, tool_length):
    """Poses of random configurations away from singularities (near them, the damped steps converge too slowly
    for 200 iterations: see the report of this test suite)."""
    kin = Kinematics(load_robot("lwr4plus", tool_length))
    rng = np.random.default_rng(int(tool_length * 100) + fast_path)
    solved = 0
    while solved < 30:
        q_true = rng.uniform(0.8 * LOWER, 0.8 * UPPER)
        kin.update(q_true)
        if np.linalg.svd(kin.jacobian(), compute_uv=False)[-1] < SINGULAR_VALUE_THRESHOLD:
            continue
        position, rotation = kin.position(), kin.rotation()
        seed = q_true + rng.uniform(-0.2, 0.2, 7)
        q = solve_ik(kin, position, rotation, seed, fast_path=fast_path)
        assert pose_error(kin, q, position, rotation) < 1e-9
        assert np.all(q > LOWER) and np.all(q < UPPER)
        np.testing.assert_allclose(kin.q, q)  # the cache is left at the solution
        solved += 1


@FAST
def test_the_solution_stays_on_the_seeds_branch(fast_path):
    """Newton steps from a seed next to a solution converge to that solution, not to another self-motion pose."""
    kin = Kinematics()
    q_true = np.array([0.4, 0.6, -0.3, -1.2, 0.5, 0.9, -0.2])
    kin.update(q_true)
    q = solve_ik(kin, kin.position(), kin.rotation(), q_true + 0.01, fast_path=fast_path)
    assert np.abs(q - q_true).max() < 0.05


@FAST
@pytest.mark.parametrize("distance", [3.0, 1.5])
def test_an_unreachable_pose_is_refused(fast_path, distance):
    kin = Kinematics()
    with pytest.raises(ConfigurationError, match="unreachable"):
        solve_ik(kin, [distance, 0.0, 0.5], np.eye(3), np.full(7, 0.3), fast_path=fast_path)


@FAST
def test_a_solution_outside_the_joint_limits_is_not_returned(fast_path):
    """The seed itself solves the pose exactly, but its joint 1 is beyond 170 deg."""
    kin = Kinematics()
    q_outside = np.array([np.radians(175.0), 0.5, 0.2, -1.0, 0.3, 0.6, 0.1])
    kin.update(q_outside)
    with pytest.raises(ConfigurationError, match="within the joint limits"):
        solve_ik(kin, kin.position(), kin.rotation(), q_outside, fast_path=fast_path)


def test_bad_input_is_refused():
    kin = Kinematics()
    with pytest.raises(ValueError, match=r"seed must have shape \(7,\)"):
        solve_ik(kin, [0.5, 0.0, 0.5], np.eye(3), np.zeros(6))
    with pytest.raises(ValueError, match="position must be finite"):
        solve_ik(kin, [np.nan, 0.0, 0.5], np.eye(3), np.zeros(7))


def test_solve_from_any_takes_the_first_seed_that_works():
    kin = Kinematics()
    q_true = np.array([0.2, 0.7, 0.1, -1.1, 0.2, 0.8, 0.3])
    kin.update(q_true)
    position, rotation = kin.position(), kin.rotation()
    outside = q_true.copy()
    outside[0] = np.radians(175.0)
    q = solve_ik_from_any(kin, position, rotation, [outside, q_true + 0.05])
    assert pose_error(kin, q, position, rotation) < 1e-9
    with pytest.raises(ConfigurationError, match="unreachable within the joint limits from 2 seeds"):
        solve_ik_from_any(kin, [3.0, 0.0, 0.5], np.eye(3), [np.zeros(7), np.full(7, 0.2)])


def test_rotation_error_is_pinocchios_log_of_desired_times_actual_transposed():
    rng = np.random.default_rng(7)
    for _ in range(100):
        a, b = (pin.exp3(rng.normal(size=3)) for _ in range(2))
        expected = pin.log3(a @ b.T)
        if np.linalg.norm(expected) > 3.1:
            continue
        np.testing.assert_allclose(rotation_error(a, b), expected, atol=1e-9)


def test_ik_matches_the_reference():
    kinematics = Kinematics()
    rng = np.random.default_rng(3)
    solved = 0
    for _ in range(20):
        target = rng.uniform(0.7 * position_limits()[0], 0.7 * position_limits()[1])
        kinematics.update(target)
        position, rotation = kinematics.position(), kinematics.rotation()
        seed = target + rng.normal(scale=0.1, size=7)
        try:
            reference = solve_ik(kinematics, position, rotation, seed, fast_path=False)
        except ConfigurationError:  # near singular targets converge too slowly, in both
            with pytest.raises(ConfigurationError, match="no inverse-kinematics solution"):
                solve_ik(kinematics, position, rotation, seed)
            continue
        np.testing.assert_allclose(solve_ik(kinematics, position, rotation, seed), reference, atol=1e-9)
        solved += 1
    assert solved >= 15


def test_follow_poses_reaches_each_pose_with_minimum_norm_steps_and_ignores_the_limits():
    kinematics = Kinematics()
    start = np.array([0.2, 0.6, -0.3, -1.5, 0.4, 0.9, 0.1])
    p0, rotation = kinematics.pose_at(start)
    quat = quat_from_matrix(rotation)
    positions = np.array([p0 + np.array([0.0, 0.04, -0.03]) * k for k in range(1, 6)])
    path = follow_poses(kinematics, positions, np.tile(quat, (5, 1)), start)
    assert path.shape == (5, 7)
    for q, target in zip(path, positions, strict=True):
        np.testing.assert_allclose(kinematics.pose_at(q)[0], target, atol=1e-9)
    # Minimum-norm steps: no self-motion added, so each step is (almost) orthogonal to the null space.
    kinematics.update(start)
    null = np.linalg.svd(kinematics.jacobian())[2][-1]
    assert abs(null @ (path[0] - start)) < 0.05 * np.linalg.norm(path[0] - start)
    # A pose beyond q4's limit is still followed: the configuration is returned, not refused.
    bent = start.copy()
    bent[3] = -2.05
    p_bent, r_bent = kinematics.pose_at(np.array([*bent[:3], -2.3, *bent[4:]]))
    beyond = follow_poses(kinematics, p_bent[None], quat_from_matrix(r_bent)[None], bent, max_iterations=30)[0]
    np.testing.assert_allclose(kinematics.pose_at(beyond)[0], p_bent, atol=1e-8)
    assert beyond[3] < kinematics.position_limits()[0][3]
