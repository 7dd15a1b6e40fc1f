"""The compiled step's inputs: the task sampled at the control steps, for any bounds and task frame."""

import numpy as np
import pytest

from bfr_gym.control import BoundedRedundancyController, FreeRegion
from bfr_gym.control.inputs import sample_task
from bfr_gym.core.rotations import rotation_about
from bfr_gym.errors import ConfigurationError
from bfr_gym.paths import LinePath, PathTiming
from bfr_gym.robot import Kinematics
from tests.control.oracle import ReferenceController

Q0 = np.radians([-71.0, -26.0, 11.0, 75.0, -5.0, -80.0, -60.0])


def timing_from_q0(kinematics):
    kinematics.update(Q0)
    start = kinematics.position()
    return PathTiming(LinePath(start, start + np.array([0.0, 0.2, 0.0]), kinematics.quaternion()), 0.1)


def shrinking(s, t):
    """A user's schedule: bounds that close in time (not a built-in)."""
    side = max(0.0, 0.1 - 0.05 * t)
    return np.array([-side, -0.5 * side]), np.array([side, 0.2])


def test_samples_are_the_timing_and_region_at_each_control_step():
    timing = timing_from_q0(Kinematics())
    region = FreeRegion(["x", "rz"], shrinking, frame=lambda s: rotation_about("z", 0.3 * s))
    dt, first = 0.002, 40
    task = sample_task(timing, region, np.arange(first, first + 5) * dt, first, lookahead=1.0)
    for row in range(5):
        t = (first + row) * dt
        s, position, quat, velocity = timing.target(t)
        assert task.progress[row] == s
        np.testing.assert_array_equal(task.position[row], position)
        np.testing.assert_array_equal(task.quat[row], quat)
        np.testing.assert_array_equal(task.velocity[row], velocity)
        np.testing.assert_array_equal(task.frame_t[row], region.frame(s).T)
        lower, upper = region.bounds(s, t)
        np.testing.assert_array_equal(task.error_lower[row], -upper)
        np.testing.assert_array_equal(task.error_upper[row], -lower)
        later_lower, later_upper = region.bounds(timing.progress(t + 1.0), t + 1.0)
        np.testing.assert_array_equal(task.later_error_lower[row], -later_upper)
        np.testing.assert_array_equal(task.later_error_upper[row], -later_lower)
        np.testing.assert_array_equal(task.remaining[row], timing.path.position(1.0) - position)


def test_user_schedules_and_moving_frames_run_compiled_and_equal_the_oracle():
    timing = timing_from_q0(Kinematics())
    region = FreeRegion(["x", "rz"], shrinking, frame=lambda s: rotation_about("z", 0.3 * s))
    compiled = BoundedRedundancyController(Kinematics(), timing, region)
    reference = ReferenceController(Kinematics(), timing, region)
    rng = np.random.default_rng(3)
    q = Q0.copy()
    for k in range(200):
        qdot_n = rng.normal(size=7)
        a, b = compiled.compute(q, k * 0.001, qdot_n), reference.compute(q, k * 0.001, qdot_n)
        np.testing.assert_allclose(a.joint_velocity, b.joint_velocity, atol=1e-11, rtol=0)
        np.testing.assert_allclose(a.bound_lower, b.bound_lower, atol=1e-15, rtol=0)
        assert a.self_motion_scale == pytest.approx(b.self_motion_scale, abs=1e-11)
        q = q + 0.001 * a.joint_velocity


def test_the_loop_window_is_resampled_where_it_ends():
    controller = BoundedRedundancyController(Kinematics(), timing_from_q0(Kinematics()), FreeRegion("none"))
    first = controller.inputs
    assert controller.inputs_for(10, 21) is first  # inside the first window
    later = controller.inputs_for(first.task.progress.shape[0] - 5, 21)
    assert later is not first and later.task.first == first.task.progress.shape[0] - 5
    assert later.work is first.work  # one scratch memory (and kinematics cache) per controller


def test_impossible_user_bounds_are_refused_when_sampled():
    timing = timing_from_q0(Kinematics())

    def inverted_later(s, t):
        return (np.array([-0.1]), np.array([0.1])) if t < 0.5 else (np.array([0.1]), np.array([0.2]))

    region = FreeRegion("x", inverted_later)
    with pytest.raises(ConfigurationError, match="lower <= 0 <= upper"):
        BoundedRedundancyController(Kinematics(), timing, region)
