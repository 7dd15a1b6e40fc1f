"""run_kinematic: the recorded rows, completion, and the abort at a joint limit."""

import numpy as np
import pytest

from bfr_gym.control import BoundedRedundancyController, ConstantBounds, FreeRegion, GoalShrinkingBounds, run_kinematic
from bfr_gym.control.rollout import GOAL_ORIENTATION_TOLERANCE, GOAL_POSITION_TOLERANCE
from bfr_gym.errors import InputError
from bfr_gym.paths import PathTiming
from bfr_gym.robot import Kinematics
from tests.control.support import BOUND_TOLERANCE, path_from

Q_WORK = np.radians([-71.0, -26.0, 11.0, 75.0, -5.0, -80.0, -60.0])


def controller_from(q0, axes, lower, upper, speed=0.1, length=0.05, shrinking=False, **kwargs):
    kin = Kinematics()
    timing = PathTiming(path_from(kin, q0, np.array([0.3, 1.0, -0.2]), length), speed)
    lower, upper = np.array(lower, dtype=float), np.array(upper, dtype=float)
    bounds = None
    if len(lower):
        bounds = GoalShrinkingBounds(timing.path, lower, upper) if shrinking else ConstantBounds(lower, upper)
    return BoundedRedundancyController(kin, timing, FreeRegion(axes, bounds), **kwargs)


def test_a_completed_run_records_every_step_of_the_plant():
    """The region closes at the goal (GoalShrinkingBounds), so the random self-motion must end there."""
    controller = controller_from(Q_WORK, ["ry", "rz"], [-0.1, -0.05], [0.2, 0.05], shrinking=True)
    rng = np.random.default_rng(0)
    rollout = run_kinematic(controller, Q_WORK, lambda q, t: rng.normal(size=7), settle_time=0.1)
    steps = round((controller.timing.duration + 0.1) / controller.dt)
    assert rollout.completed and rollout.aborted_joint is None and rollout.abort_time is None
    assert rollout.q.shape == (steps + 1, 7)
    for name in ("deviation", "bound_lower", "bound_upper"):
        assert getattr(rollout, name).shape == (steps + 1, 6)
    np.testing.assert_allclose(rollout.time, np.arange(steps + 1) * controller.dt, atol=1e-12)
    np.testing.assert_array_equal(rollout.q[0], Q_WORK)
    np.testing.assert_array_equal(rollout.joint_velocity[-1], np.zeros(7))
    np.testing.assert_allclose(rollout.q[1:], rollout.q[:-1] + controller.dt * rollout.joint_velocity[:-1], atol=1e-15)
    # The deviation rows are the controller's measurement at (q, t) of that row.
    for k in (0, steps // 2, steps):
        deviation, lower, upper = controller.deviation(rollout.q[k], rollout.time[k])
        np.testing.assert_allclose(rollout.deviation[k], deviation, atol=1e-15)
        np.testing.assert_array_equal(rollout.bound_lower[k], lower)
        np.testing.assert_array_equal(rollout.bound_upper[k], upper)
        np.testing.assert_allclose(rollout.tcp_position[k], controller.kinematics.pose_at(rollout.q[k])[0])
        np.testing.assert_allclose(rollout.target_position[k], controller.timing.target(rollout.time[k])[1])
    excess = np.maximum(rollout.deviation - rollout.bound_upper, rollout.bound_lower - rollout.deviation)
    assert rollout.max_violation == pytest.approx(max(0.0, excess[:, controller.region.mask].max()), abs=1e-18)
    assert rollout.max_violation <= BOUND_TOLERANCE
    assert rollout.final_position_error <= GOAL_POSITION_TOLERANCE
    assert rollout.final_orientation_error <= GOAL_ORIENTATION_TOLERANCE
    np.testing.assert_array_equal(rollout.bound_upper[-1], np.zeros(6))
    assert rollout.final_position_error == pytest.approx(np.linalg.norm(rollout.deviation[-1, :3]), abs=1e-12)
    assert np.all(np.abs(rollout.joint_velocity) <= controller.velocity_limits + 1e-9)


def test_a_run_aborts_when_a_joint_reaches_its_limit_and_stops_it_there():
    """Every direction free and wide: qdot_n = +1 rad/s on joint 7 drives it into its limit within 3 steps."""
    q0 = Q_WORK.copy()
    q0[6] = np.radians(170.0) - 0.0025
    wide = [0.5] * 6
    controller = controller_from(q0, ["x", "y", "z", "rx", "ry", "rz"], [-0.5] * 6, wide, self_motion_limit=5.0)
    push = np.array([0, 0, 0, 0, 0, 0, 1.0])
    rollout = run_kinematic(controller, q0, lambda q, t: push)
    assert rollout.aborted_joint == 7
    assert not rollout.completed
    assert rollout.q[-1, 6] == controller.upper_limits[6]
    assert np.all(rollout.q[-1] <= controller.upper_limits) and np.all(rollout.q[-1] >= controller.lower_limits)
    assert rollout.abort_time == rollout.time[-1]
    assert 2 <= len(rollout.time) <= 5
    assert rollout.abort_time == pytest.approx((len(rollout.time) - 1) * controller.dt)
    # The row before the stop holds the velocity that actually took the joint to its limit.
    np.testing.assert_allclose(rollout.q[-2] + controller.dt * rollout.joint_velocity[-2], rollout.q[-1], atol=1e-15)
    np.testing.assert_array_equal(rollout.joint_velocity[-1], np.zeros(7))
    # Stopped near the start: the goal is most of the path away.
    assert rollout.final_position_error == pytest.approx(controller.timing.path.length, rel=0.1)


def test_a_bad_start_is_refused():
    controller = controller_from(Q_WORK, "none", (), ())
    with pytest.raises(InputError, match=r"q0 must have shape \(7,\)"):
        run_kinematic(controller, np.zeros(6), lambda q, t: np.zeros(7))
