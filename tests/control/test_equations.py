"""Eqs. (5)-(13) of Žlajpah & Petrič (2019), each against the paper's formula or an independent computation.

The compiled equations act on one direction (or take the control step's buffers); :class:`eq` applies them to
whole arrays, as the formulas are written.
"""

from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

from bfr_gym.control import equations as compiled
from bfr_gym.control.region import AXIS_NAMES
from bfr_gym.core.linalg import SCRATCH_SIZE, damped_pseudo_inverse
from bfr_gym.core.rotations import quat_from_matrix
from tests.control.support import random_configurations, shared_kinematics, smallest_singular_value


def _joint_velocity(pinv, jacobian, xdot, qdot_n):
    out, projected = np.empty(7), qdot_n - pinv @ (jacobian @ qdot_n)
    no_rows = np.empty(0, dtype=np.int64)
    compiled.joint_velocity_into(
        xdot, projected, 1.0, np.ascontiguousarray(pinv), False, no_rows, no_rows, np.empty(SCRATCH_SIZE), out
    )
    return out


def _pose_error(p_d, quat_d, p, quat):
    out = np.empty(6)
    compiled.pose_error_into(p_d, quat_d, p, quat, out)
    return out


def _free_self_motion(jacobian, constrained, constrained_pinv, qdot_n):
    projected = qdot_n - constrained_pinv @ (constrained @ qdot_n)
    return np.array([compiled.free_self_motion(np.ascontiguousarray(row), projected) for row in jacobian])


eq = SimpleNamespace(
    joint_velocity=_joint_velocity,
    task_velocity=np.vectorize(compiled.task_velocity),
    combined_task_velocity=np.vectorize(compiled.combined_task_velocity),
    pose_error=_pose_error,
    dead_zone=np.vectorize(compiled.dead_zone),
    free_self_motion=_free_self_motion,
    saturate=np.vectorize(compiled.saturate),
    dead_zone_edges=np.vectorize(compiled.dead_zone_edges),
    joint_limit_avoidance=compiled.joint_limit_avoidance,
)


def full_rank_jacobians(count: int, seed: int, min_singular_value: float = 0.05):
    kin = shared_kinematics()
    for q in random_configurations(4 * count, seed):
        if smallest_singular_value(kin, q) > min_singular_value:
            yield kin.jacobian()
            count -= 1
            if count == 0:
                return
    raise AssertionError("too few full-rank configurations drawn")


# -- eq. (5) ------------------------------------------------------------------------------------------


def test_eq5_projection_leaves_the_task_velocity_unchanged():
    rng = np.random.default_rng(5)
    for jacobian in full_rank_jacobians(30, seed=50):
        pinv = np.linalg.pinv(jacobian)
        v = rng.normal(size=7) * 10.0
        projected = (np.eye(7) - pinv @ jacobian) @ v
        assert np.linalg.norm(jacobian @ projected) < 1e-10 * np.linalg.norm(v)
        xdot = rng.normal(size=6)
        qdot = eq.joint_velocity(pinv, jacobian, xdot, v)
        np.testing.assert_allclose(jacobian @ qdot, xdot, atol=1e-10)
        # The null-space part is the only difference that qdot_n makes.
        np.testing.assert_allclose(qdot - eq.joint_velocity(pinv, jacobian, xdot, np.zeros(7)), projected, atol=1e-10)


def test_eq5_with_the_damped_inverse_tracks_exactly_away_from_singularities():
    rng = np.random.default_rng(6)
    for jacobian in full_rank_jacobians(20, seed=60):
        xdot, v = rng.normal(size=6), rng.normal(size=7) * 1e3
        qdot = eq.joint_velocity(damped_pseudo_inverse(jacobian), jacobian, xdot, v)
        np.testing.assert_allclose(jacobian @ qdot, xdot, atol=1e-9)


def test_eq5_is_the_paper_formula():
    rng = np.random.default_rng(7)
    pinv, jacobian = rng.normal(size=(7, 6)), rng.normal(size=(6, 7))
    xdot, v = rng.normal(size=6), rng.normal(size=7)
    expected = pinv @ xdot + (np.eye(7) - pinv @ jacobian) @ v
    np.testing.assert_allclose(eq.joint_velocity(pinv, jacobian, xdot, v), expected, atol=1e-12)


# -- eqs. (6) and (10) ----------------------------------------------------------------------------------


def test_eq6_and_eq10_add_feedforward_gain_times_error_and_self_motion():
    v_d = np.array([0.1, -0.2, 0.3, 0.0, 0.5, -0.6])
    error = np.array([1.0, 2.0, -3.0, 0.5, 0.0, -1.0])
    kp = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    np.testing.assert_allclose(eq.task_velocity(v_d, kp, error), v_d + kp * error)
    np.testing.assert_allclose(eq.task_velocity(v_d, 10.0, error), v_d + 10.0 * error)
    sat = np.array([0.0, 0.0, 0.0, 0.0, 0.7, 0.0])
    np.testing.assert_allclose(eq.combined_task_velocity(v_d, kp, error, sat), v_d + kp * error + sat)


# -- eq. (7) ------------------------------------------------------------------------------------------


def random_rotation(rng: np.random.Generator, max_angle: float = 3.0) -> np.ndarray:
    axis = rng.normal(size=3)
    result: np.ndarray = pin.exp3(axis / np.linalg.norm(axis) * rng.uniform(0.0, max_angle))
    return result


def test_eq7_matches_pinocchio_log3_of_desired_times_actual_transposed():
    rng = np.random.default_rng(8)
    for _ in range(200):
        r_d, r = random_rotation(rng), random_rotation(rng)
        if np.linalg.norm(pin.log3(r_d @ r.T)) > 3.1:  # the log is ambiguous at pi
            continue
        p_d, p = rng.normal(size=3), rng.normal(size=3)
        error = eq.pose_error(p_d, quat_from_matrix(r_d), p, quat_from_matrix(r))
        np.testing.assert_allclose(error[:3], p_d - p, atol=1e-15)
        np.testing.assert_allclose(error[3:], pin.log3(r_d @ r.T), atol=1e-9)


def test_eq7_is_target_minus_actual():
    """A tool rotated by +0.1 rad about world y relative to the target has error -0.1 in r_y."""
    target = quat_from_matrix(np.eye(3))
    actual = quat_from_matrix(pin.exp3(np.array([0.0, 0.1, 0.0])))
    error = eq.pose_error(np.zeros(3), target, np.array([0.0, 0.0, 0.2]), actual)
    np.testing.assert_allclose(error, [0, 0, -0.2, 0, -0.1, 0], atol=1e-15)


def test_eq7_does_not_depend_on_the_quaternion_sign():
    rng = np.random.default_rng(9)
    q_d, q = quat_from_matrix(random_rotation(rng, 2.0)), quat_from_matrix(random_rotation(rng, 2.0))
    reference = eq.pose_error(np.zeros(3), q_d, np.zeros(3), q)
    for a, b in ((-q_d, q), (q_d, -q), (-q_d, -q)):
        np.testing.assert_allclose(eq.pose_error(np.zeros(3), a, np.zeros(3), b), reference, atol=1e-14)


def test_eq7_error_is_zero_at_the_target():
    q = quat_from_matrix(random_rotation(np.random.default_rng(10)))
    p = np.array([0.3, -0.2, 0.5])
    np.testing.assert_allclose(eq.pose_error(p, q, p, q), np.zeros(6), atol=1e-15)


# -- eq. (8) ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("error", "expected"),
    [
        (0.2, 0.0),  # exactly at the upper edge: still inside
        (0.2 + 1e-12, 1e-12),  # just outside
        (0.2 - 1e-12, 0.0),  # just inside
        (0.5, 0.3),
        (-0.1, 0.0),  # exactly at the lower edge
        (-0.1 - 1e-12, -1e-12),
        (-0.1 + 1e-12, 0.0),
        (-0.4, -0.3),
        (0.0, 0.0),
        (0.05, 0.0),
    ],
)
def test_eq8_dead_zone_at_and_around_its_edges(error, expected):
    result = eq.dead_zone(np.array([error]), np.array([-0.1]), np.array([0.2]))
    np.testing.assert_allclose(result, [expected], rtol=1e-3, atol=1e-18)
    assert np.sign(result[0]) == np.sign(expected)


def test_eq8_is_elementwise_and_continuous():
    lower, upper = np.array([-0.1, -0.3, 0.0]), np.array([0.2, 0.0, 0.0])
    errors = np.linspace(-1, 1, 2001)
    values = np.array([eq.dead_zone(np.full(3, e), lower, upper) for e in errors])
    assert np.abs(np.diff(values, axis=0)).max() <= np.diff(errors).max() + 1e-15  # slope 0 or 1: continuous
    for i in range(3):
        expected = np.where(errors > upper[i], errors - upper[i], np.where(errors < lower[i], errors - lower[i], 0))
        np.testing.assert_array_equal(values[:, i], expected)


def test_eq8_with_a_zero_width_zone_is_the_plain_error_offset():
    errors = np.array([-0.2, -1e-9, 0.0, 1e-9, 0.3])
    np.testing.assert_array_equal(eq.dead_zone(errors, np.zeros(5), np.zeros(5)), errors)


# -- eq. (9) ------------------------------------------------------------------------------------------


def test_eq9_self_motion_is_zero_in_every_non_free_direction():
    rng = np.random.default_rng(11)
    jacobians = list(full_rank_jacobians(20, seed=90))
    for trial in range(120):
        jacobian = jacobians[trial % len(jacobians)]
        k = int(rng.integers(1, 6))
        free = np.sort(rng.choice(6, size=k, replace=False))
        constrained = np.setdiff1d(np.arange(6), free)
        j_a = jacobian[constrained]
        qdot_n = rng.normal(size=7) * 10.0 ** rng.uniform(-2, 3)
        xdot_a = eq.free_self_motion(jacobian, j_a, damped_pseudo_inverse(j_a), qdot_n)
        scale = float(np.linalg.norm(jacobian, 2) * np.linalg.norm(qdot_n))
        assert np.abs(xdot_a[constrained]).max() <= 1e-12 * scale, [AXIS_NAMES[i] for i in free]
        # ... and it is what the projected joint velocity does in the free directions.
        projected = qdot_n - np.linalg.pinv(j_a) @ (j_a @ qdot_n)
        np.testing.assert_allclose(xdot_a, jacobian @ projected, atol=1e-10 * scale)


def test_eq9_with_every_direction_free_is_the_whole_task_velocity():
    rng = np.random.default_rng(12)
    jacobian = next(full_rank_jacobians(1, seed=91))
    qdot_n = rng.normal(size=7)
    empty = jacobian[[]]
    np.testing.assert_allclose(
        eq.free_self_motion(jacobian, empty, damped_pseudo_inverse(empty), qdot_n), jacobian @ qdot_n, atol=1e-14
    )


def test_eq9_with_no_direction_free_is_zero():
    rng = np.random.default_rng(13)
    jacobian = next(full_rank_jacobians(1, seed=92))
    xdot_a = eq.free_self_motion(jacobian, jacobian, damped_pseudo_inverse(jacobian), rng.normal(size=7))
    assert np.abs(xdot_a).max() < 1e-12


# -- eq. (11) -----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (1.0, 1.0),  # exactly at a_max
        (1.0 + 1e-12, 1.0),
        (1.0 - 1e-12, 1.0 - 1e-12),
        (-0.5, -0.5),  # exactly at a_min
        (-0.5 - 1e-12, -0.5),
        (-0.5 + 1e-12, -0.5 + 1e-12),
        (1e300, 1.0),
        (-1e300, -0.5),
        (0.0, 0.0),
    ],
)
def test_eq11_saturation_at_and_around_its_limits(value, expected):
    assert eq.saturate(np.array([value]), 1.0, -0.5)[0] == expected


def test_eq11_broadcasts_per_axis_limits_and_zero_limits_give_zero():
    values = np.array([3.0, -3.0, 0.2, -0.2])
    np.testing.assert_array_equal(
        eq.saturate(values, np.array([1.0, 1.0, 0.0, 0.1]), np.array([-2.0, -2.0, 0.0, -0.1])), [1.0, -2.0, 0.0, -0.1]
    )


# -- eq. (12) -----------------------------------------------------------------------------------------


def test_eq12_is_the_paper_formula():
    rng = np.random.default_rng(14)
    xi_lo, xi_hi = -rng.uniform(0, 1, 5), rng.uniform(0, 1, 5)
    x_lo, x_hi = -rng.uniform(0, 2, 5), rng.uniform(0, 2, 5)
    kp = rng.uniform(1, 200, 5)
    lower_edge, upper_edge = eq.dead_zone_edges(xi_lo, xi_hi, x_lo, x_hi, kp)
    np.testing.assert_allclose(upper_edge, xi_hi - x_hi / kp, rtol=1e-15)
    np.testing.assert_allclose(lower_edge, xi_lo - x_lo / kp, rtol=1e-15)


def test_eq12_edges_make_pull_back_cancel_the_largest_self_motion_at_the_bound():
    """At e = xibar: K_p (e - ebar) = xbar, and at e = xi_under: K_p (e - e_under) = x_under."""
    kp, xi_lo, xi_hi, xbar = 100.0, np.array([-0.3]), np.array([0.1]), np.array([1.0])
    lower_edge, upper_edge = eq.dead_zone_edges(xi_lo, xi_hi, -xbar, xbar, kp)
    np.testing.assert_allclose(kp * eq.dead_zone(xi_hi, lower_edge, upper_edge), xbar, rtol=1e-12)
    np.testing.assert_allclose(kp * eq.dead_zone(xi_lo, lower_edge, upper_edge), -xbar, rtol=1e-12)
    np.testing.assert_allclose(upper_edge, [0.09])
    np.testing.assert_allclose(lower_edge, [-0.29])


# -- eq. (13) -----------------------------------------------------------------------------------------

LIMIT = np.radians([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0])


def test_eq13_is_zero_in_the_middle_band_and_at_its_edges():
    rng = np.random.default_rng(15)
    for _ in range(100):
        q = rng.uniform(-0.9 * LIMIT, 0.9 * LIMIT)
        np.testing.assert_array_equal(eq.joint_limit_avoidance(q, -LIMIT, LIMIT, 0.9, 10.0), np.zeros(7))
    for edge in (0.9 * LIMIT, -0.9 * LIMIT):
        np.testing.assert_array_equal(eq.joint_limit_avoidance(edge, -LIMIT, LIMIT, 0.9, 10.0), np.zeros(7))


def test_eq13_pushes_back_towards_the_band_with_the_paper_magnitude():
    gain = np.arange(1.0, 8.0)
    above = 0.95 * LIMIT
    np.testing.assert_allclose(eq.joint_limit_avoidance(above, -LIMIT, LIMIT, 0.9, gain), gain * (0.9 - 0.95) * LIMIT)
    below = -0.97 * LIMIT
    result = eq.joint_limit_avoidance(below, -LIMIT, LIMIT, 0.9, gain)
    np.testing.assert_allclose(result, gain * (-0.9 + 0.97) * LIMIT)
    assert np.all(result > 0)
    assert np.all(eq.joint_limit_avoidance(above, -LIMIT, LIMIT, 0.9, gain) < 0)
    # Just outside the band the push is small and has the right sign.
    just_above = 0.9 * LIMIT + 1e-9
    np.testing.assert_allclose(eq.joint_limit_avoidance(just_above, -LIMIT, LIMIT, 0.9, 2.0), -2e-9, rtol=1e-5)


def test_eq13_mixed_joints_and_asymmetric_limits():
    # The band q_mid +- a (q_max - q_min) / 2: [-0.85, 1.85], [0.55, 1.45], [-1.925, -0.575].
    lower, upper = np.array([-1.0, 0.5, -2.0]), np.array([2.0, 1.5, -0.5])
    q = np.array([1.9, 0.2, -1.5])  # above the band; below it; inside it
    np.testing.assert_allclose(eq.joint_limit_avoidance(q, lower, upper, 0.9, 3.0), [3 * (1.85 - 1.9), 3 * 0.35, 0])


def test_eq13_is_the_papers_formula_for_symmetric_limits_and_stays_inside_asymmetric_ones():
    upper = np.radians([170.0, 120.0, 170.0])
    q = np.radians([160.0, -115.0, 10.0])
    np.testing.assert_array_equal(
        eq.joint_limit_avoidance(q, -upper, upper, 0.9, 10.0),
        10.0 * np.where(q > 0.9 * upper, 0.9 * upper - q, np.where(q < -0.9 * upper, -0.9 * upper - q, 0.0)),
    )
    # The Panda's elbow, -176 .. -4 deg: a q_max would be -3.6 deg, beyond the limit; the band ends inside it.
    lower, upper = np.radians([-176.0]), np.radians([-4.0])
    assert eq.joint_limit_avoidance(np.radians([-6.0]), lower, upper, 0.9, 10.0)[0] < 0.0
