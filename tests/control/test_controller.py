"""BoundedRedundancyController: the paper's formulas where they apply, the bound's sign conventions, the task
frame, input checks, and what the Guarantee docstring promises in deterministic cases.

The randomised (hypothesis) checks of the guarantee are in test_controller_properties.py.
"""

import numpy as np
import pinocchio as pin
import pytest

from bfr_gym import case_study
from bfr_gym.control import BoundedRedundancyController, ConstantBounds, FreeRegion
from bfr_gym.control.safety import CHECK_SLACK
from bfr_gym.core.rotations import quat_from_matrix, rotation_about
from bfr_gym.errors import BfrGymError, ConfigurationError, InputError
from bfr_gym.paths import LinePath, PathTiming
from bfr_gym.robot import Kinematics
from bfr_gym.robot.catalog import load_robot
from tests.control.oracle import ReferenceController
from tests.control.support import BOUND_TOLERANCE, SPEED_TOLERANCE, path_from, run_loop, smallest_singular_value

#: A non-singular configuration (the case study's start region, sigma_min about 0.19).
Q_WORK = np.radians([-71.0, -26.0, 11.0, 75.0, -5.0, -80.0, -60.0])
#: The library's compiled controller and the numpy oracle (tests/control/oracle.py).
IMPLEMENTATIONS = pytest.mark.parametrize("implementation", ["auto", "reference"])


def make_controller(
    axes, lower=(), upper=(), *, q0=Q_WORK, offset=(0.0,) * 6, direction=(0.0, 1.0, 0.0), at_time=0.0, **kwargs
) -> BoundedRedundancyController:
    """Controller for a 0.2 m line (0.1 m/s unless ``speed`` is given) whose target at ``at_time`` is the TCP
    pose of ``q0`` moved by ``offset``.

    ``offset`` is the robot's *deviation* from that target (position [m] and rotation vector [rad], world axes).
    """
    kin = Kinematics()
    kin.update(q0)
    position, rotation = kin.position(), kin.rotation()
    offset = np.asarray(offset, dtype=float)
    speed = kwargs.pop("speed", 0.1)
    unit = np.asarray(direction, dtype=float)
    start = position - offset[:3] - min(0.2, speed * at_time) * unit
    target_rotation = pin.exp3(-offset[3:]) @ rotation
    path = LinePath(start, start + 0.2 * unit, quat_from_matrix(target_rotation))
    timing = PathTiming(path, speed)
    bounds = ConstantBounds(np.array(lower, dtype=float), np.array(upper, dtype=float)) if len(lower) else None
    region = FreeRegion(axes, bounds, frame=kwargs.pop("frame", None))
    kind = ReferenceController if kwargs.pop("implementation", "auto") == "reference" else BoundedRedundancyController
    return kind(kin, timing, region, **kwargs)  # type: ignore[return-value]


def independent_command(controller, q, t, qdot_n):
    """Eqs. (5)-(11) written out with numpy's pinv and pinocchio's log3 (world task frame, static bounds)."""
    kin = Kinematics(controller.kinematics.arm)
    kin.update(q)
    timing = controller.timing
    s = timing.progress(t)
    p_d = timing.path.position(s)
    r_d = pin.Quaternion(*timing.path.quaternion(s)).toRotationMatrix()  # constructor order (w, x, y, z)
    error = np.concatenate([p_d - kin.position(), pin.log3(r_d @ kin.rotation().T)])
    v_d = timing.path.derivative(s) / timing.duration if t < timing.duration else np.zeros(6)  # then hold the end
    jacobian = kin.jacobian()
    free = controller.region.mask
    kp, xbar = controller.kp, controller.self_motion_limit
    lower, upper = controller.region.bounds(s, t)
    err_lo, err_hi = -upper, -lower  # the bounds are on the deviation, which is -e
    e_hat = error.copy()
    lo_edge, hi_edge = err_lo + xbar[free] / kp[free], err_hi - xbar[free] / kp[free]  # eq. (12)
    e = error[free]
    e_hat[free] = np.where(e > hi_edge, e - hi_edge, np.where(e < lo_edge, e - lo_edge, 0.0))  # eq. (8)
    j_a = jacobian[~free]
    xdot_a = jacobian @ (qdot_n - np.linalg.pinv(j_a) @ j_a @ qdot_n) if j_a.size else jacobian @ qdot_n  # eq. (9)
    sat = np.zeros(6)
    sat[free] = np.clip(xdot_a[free], -xbar[free], xbar[free])  # eq. (11)
    xdot_c = v_d + kp * e_hat + sat  # eq. (10)
    pinv = np.linalg.pinv(jacobian)
    return pinv @ xdot_c + (np.eye(7) - pinv @ jacobian) @ qdot_n, error  # eq. (5)


# -- the paper's law where nothing needs the safety additions -----------------------------------------


@IMPLEMENTATIONS
def test_without_free_axes_the_command_is_eqs_5_to_7(implementation):
    qdot_n = np.array([0.3, -0.2, 0.1, 0.4, -0.1, 0.2, 0.3])
    for t in (0.0, 0.5, 1.9, 2.5):  # at the start, during and after the motion (duration 2 s)
        offset = (0.0002, -0.0001, 0.0003, 0.001, -0.002, 0.0005)
        # The offset (up to 2 mrad) is beyond the default tracking tolerance: widen it to see eqs. 5-7 alone.
        controller = make_controller(
            "none", offset=offset, at_time=t, implementation=implementation, tracking_tolerance=0.01
        )
        step = controller.compute(Q_WORK, t, qdot_n)
        expected, error = independent_command(controller, Q_WORK, t, qdot_n)
        np.testing.assert_allclose(step.error, error, atol=1e-12)
        np.testing.assert_allclose(step.joint_velocity, expected, atol=1e-9)
        assert step.self_motion_scale == 1.0 and not step.task_velocity_limited and step.predicted_violation == 0.0
        np.testing.assert_array_equal(step.bound_lower, np.zeros(6))
        np.testing.assert_array_equal(step.bound_upper, np.zeros(6))


@pytest.mark.parametrize(
    "offset",
    [
        (0.0,) * 6,  # on the path: inside the dead-zone
        (0.0495, 0.0, 0.0, 0.0, 0.0, -0.07),  # beyond the dead-zone edge in x, inside in r_z
        (-0.0295, 0.0, 0.0, 0.0, 0.0, 0.0995),  # beyond the other edge in x, and beyond the one in r_z
    ],
)
@IMPLEMENTATIONS
def test_with_static_bounds_the_command_is_eqs_5_to_12(offset, implementation):
    controller = make_controller(
        ["x", "rz"],
        [-0.03, -0.08],
        [0.05, 0.1],
        offset=offset,
        self_motion_limit=0.2,
        at_time=0.3,
        implementation=implementation,
    )
    qdot_n = np.array([0.5, -0.4, 0.3, 0.6, -0.2, 0.4, -0.5]) * 0.4  # saturates eq. (11) in r_z
    step = controller.compute(Q_WORK, 0.3, qdot_n)
    expected, _ = independent_command(controller, Q_WORK, 0.3, qdot_n)
    np.testing.assert_allclose(step.joint_velocity, expected, atol=1e-9)
    assert step.self_motion_scale == 1.0
    np.testing.assert_array_equal(step.bound_lower, [-0.03, 0, 0, 0, 0, -0.08])
    np.testing.assert_array_equal(step.bound_upper, [0.05, 0, 0, 0, 0, 0.1])


@IMPLEMENTATIONS
def test_the_task_velocity_of_the_command_is_eq_10(implementation):
    """J qdot_c = v_d + K_p e_hat + sat(xdot_A): the null-space part adds nothing else."""
    controller = make_controller(
        ["ry"], [-0.2], [0.2], self_motion_limit=0.3, at_time=0.1, implementation=implementation
    )
    kin = Kinematics()
    kin.update(Q_WORK)
    qdot_n = np.array([0.2, 0.1, -0.3, 0.2, 0.1, -0.1, 0.4]) * 0.5
    step = controller.compute(Q_WORK, 0.1, qdot_n)
    assert step.self_motion_scale == 1.0
    jacobian = kin.jacobian()
    j_a = jacobian[[0, 1, 2, 3, 5]]
    xdot_a = jacobian @ (qdot_n - np.linalg.pinv(j_a) @ j_a @ qdot_n)
    expected = controller.timing.target(0.1)[3].copy()
    expected[4] += np.clip(xdot_a[4], -0.3, 0.3)
    np.testing.assert_allclose(jacobian @ step.joint_velocity, expected, atol=1e-9)


# -- sign conventions and eq. (12)'s equilibrium -------------------------------------------------------


def push_along(direction):
    """qdot_n that moves the TCP along ``direction`` (world task 6-vector) at every configuration."""
    kin = Kinematics()

    def policy(k, q):
        kin.update(q)
        return np.linalg.pinv(kin.jacobian()) @ np.asarray(direction, dtype=float)

    return policy


@pytest.mark.parametrize(
    ("axis", "push", "expected"),
    [("ry", +1.2, 0.1), ("ry", -1.2, -0.04), ("z", +1.2, 0.03), ("z", -1.2, -0.06)],
)
@IMPLEMENTATIONS
def test_a_saturated_push_settles_exactly_on_the_asymmetric_bound(axis, push, expected, implementation):
    """Eq. (12): where the pull-back equals the largest self-motion, i.e. on the bound, never beyond it."""
    lower, upper = (-0.04, 0.1) if axis == "ry" else (-0.06, 0.03)
    controller = make_controller([axis], [lower], [upper], speed=0.05, implementation=implementation)
    index = ("x", "y", "z", "rx", "ry", "rz").index(axis)
    direction = np.zeros(6)
    direction[index] = push
    record = run_loop(controller, Q_WORK, push_along(direction), 600)
    deviation = record.deviation[:, index]
    assert np.all(record.violation <= CHECK_SLACK)
    assert abs(deviation[-1] - expected) < 1e-4, deviation[-1]
    assert np.all(np.sign(deviation[100:]) == np.sign(expected))


def test_the_deviation_is_minus_the_error_and_bounds_are_on_the_deviation():
    controller = make_controller(["x", "ry"], [-0.01, -0.3], [0.05, 0.02], offset=(0.04, 0, 0, 0, -0.2, 0))
    deviation, lower, upper = controller.deviation(Q_WORK, 0.0)
    np.testing.assert_allclose(deviation, [0.04, 0, 0, 0, -0.2, 0], atol=1e-12)
    np.testing.assert_array_equal(lower, [-0.01, 0, 0, 0, -0.3, 0])
    np.testing.assert_array_equal(upper, [0.05, 0, 0, 0, 0.02, 0])
    step = controller.compute(Q_WORK, 0.0, np.zeros(7))
    np.testing.assert_allclose(step.error, -deviation, atol=1e-12)


def test_deviations_are_expressed_in_the_task_frame():
    """With the task frame turned 90 deg about z, task x is world y: a push along world y stops on the x bound."""
    frame = rotation_about("z", np.pi / 2)
    controller = make_controller(["x"], [-0.02], [0.03], frame=frame, direction=(1.0, 0.0, 0.0), speed=0.05)
    record = run_loop(controller, Q_WORK, push_along([0.0, 1.2, 0.0, 0.0, 0.0, 0.0]), 400)
    assert abs(record.deviation[-1, 0] - 0.03) < 1e-4
    assert np.all(record.violation <= CHECK_SLACK)
    kin = Kinematics()
    kin.update(record.q[-1])
    world = kin.position() - controller.timing.target(0.4)[1]
    np.testing.assert_allclose(world, frame @ record.deviation[-1, :3], atol=1e-12)
    assert abs(world[1] - 0.03) < 1e-4 and abs(world[0]) < 1e-3


# -- velocity limits and reporting ---------------------------------------------------------------------


@pytest.mark.parametrize("magnitude", [1e3, 1e8])
def test_huge_null_space_velocities_are_scaled_to_the_velocity_limits(magnitude):
    controller = make_controller(["x", "rz"], [-0.05, -0.2], [0.05, 0.2])
    qdot_n = magnitude * np.array([1.0, -1.0, 1.0, 1.0, -1.0, 1.0, -1.0])
    step = controller.compute(Q_WORK, 0.2, qdot_n)
    assert np.all(np.isfinite(step.joint_velocity))
    assert np.all(np.abs(step.joint_velocity) <= controller.velocity_limits + SPEED_TOLERANCE)
    assert 0.0 <= step.self_motion_scale < 1.0


def test_a_task_faster_than_the_joints_is_slowed_and_reported():
    controller = make_controller("none", speed=5.0)  # 5 m/s along the line: beyond the LWR's joint speeds
    step = controller.compute(Q_WORK, 0.01, np.zeros(7))
    assert step.task_velocity_limited
    assert np.max(np.abs(step.joint_velocity) / controller.velocity_limits) == pytest.approx(1.0, abs=1e-12)


def test_limit_reached_names_the_joints_that_the_step_takes_to_their_limit():
    """Every direction free and wide: qdot_n = +1 rad/s on joint 7 passes through almost unchanged."""
    q = Q_WORK.copy()
    q[6] = np.radians(170.0) - 0.0005
    axes, wide = ["x", "y", "z", "rx", "ry", "rz"], [0.5] * 6
    controller = make_controller(axes, [-0.5] * 6, wide, q0=q, self_motion_limit=5.0)
    push = np.array([0, 0, 0, 0, 0, 0, 1.0])
    step = controller.compute(q, 0.0, push)
    assert step.joint_velocity[6] > 0.5
    assert step.limit_reached == (6,)
    assert controller.compute(q, 0.0, -push).limit_reached == ()


def test_progress_follows_the_timing():
    controller = make_controller("none", speed=0.1)
    for t, s in ((0.0, 0.0), (1.0, 0.5), (2.0, 1.0), (3.0, 1.0)):
        assert controller.compute(Q_WORK, t, np.zeros(7)).progress == pytest.approx(s)


# -- the guarantee in a deterministic case -------------------------------------------------------------


#: A start 0.0499 inside bounds of 0.05 on x, z, r_x, r_y, r_z, on a line along world y that y may leave by 1e-4 m.
TIGHT_Y_AXES = ["x", "y", "z", "rx", "ry", "rz"]
TIGHT_Y_LOWER = [-0.05, -1e-4, -0.05, -0.05, -0.05, -0.05]
TIGHT_Y_UPPER = [0.05, 1e-4, 0.05, 0.05, 0.05, 0.05]
TIGHT_Y_OFFSET = (0.0499, 0.0, 0.0499, 0.0499, 0.0499, 0.0499)


def tight_y_controller(self_motion_limit: float, implementation: str) -> tuple[BoundedRedundancyController, np.ndarray]:
    kin = Kinematics(load_robot("lwr4plus", case_study.TOOL_LENGTH))
    q0 = case_study.start_configuration(kin)
    assert smallest_singular_value(kin, q0) > 0.15  # away from singularities
    controller = make_controller(
        TIGHT_Y_AXES,
        TIGHT_Y_LOWER,
        TIGHT_Y_UPPER,
        q0=q0,
        offset=TIGHT_Y_OFFSET,
        speed=0.125,
        self_motion_limit=self_motion_limit,
        implementation=implementation,
    )
    deviation, lower, upper = controller.deviation(q0, 0.0)
    assert np.all(deviation >= lower) and np.all(deviation <= upper)  # the start is inside the bounds
    return controller, q0


@IMPLEMENTATIONS
def test_a_command_that_keeps_the_tight_bounds_exists(implementation):
    """The same start with a small saturation xbar: no pull-back is reserved, the joints stay below 30 %."""
    controller, q0 = tight_y_controller(self_motion_limit=0.01, implementation=implementation)
    record = run_loop(controller, q0, lambda k, q: np.zeros(7), 100)
    assert record.violation.max() <= CHECK_SLACK
    assert np.all(np.abs(record.joint_velocities) <= 0.3 * controller.velocity_limits)


@IMPLEMENTATIONS
def test_guarantee_holds_without_self_motion_and_with_static_bounds(implementation):
    """Default gains (K_p = 100, xbar = 1): the docstring's proviso holds (static bounds, sigma_min(J) = 0.19, and a
    bound-respecting command exists, see the test above), so the guarantee promises <= 1e-5."""
    controller, q0 = tight_y_controller(self_motion_limit=1.0, implementation=implementation)
    record = run_loop(controller, q0, lambda k, q: np.zeros(7), 100)
    assert record.violation.max() <= BOUND_TOLERANCE


#: sigma_min(J) = 0.16; following the path (0.125 m/s along y) takes at most 12 % of any joint's speed limit.
Q_ONE_SIDED = np.radians([0.0, 0.0, 0.0, 60.0, 0.0, 60.0, 0.0])


def one_sided_controller(self_motion_limit: float, implementation: str) -> BoundedRedundancyController:
    """x may deviate to one side only, [0, 0.125] m; y, along the path, not at all. The start is on the path."""
    return make_controller(
        ["x", "y"],
        [0.0, 0.0],
        [0.125, 0.0],
        q0=Q_ONE_SIDED,
        speed=0.125,
        self_motion_limit=self_motion_limit,
        implementation=implementation,
    )


@IMPLEMENTATIONS
def test_a_one_sided_bound_is_kept_with_a_small_saturation(implementation):
    controller = one_sided_controller(0.01, implementation)
    record = run_loop(controller, Q_ONE_SIDED, lambda k, q: np.zeros(7), 100)
    assert record.violation.max() <= CHECK_SLACK
    assert np.all(np.abs(record.joint_velocities) <= 0.3 * controller.velocity_limits)


@IMPLEMENTATIONS
def test_guarantee_holds_for_a_one_sided_bound_and_a_start_on_the_path(implementation):
    controller = one_sided_controller(1.0, implementation)
    record = run_loop(controller, Q_ONE_SIDED, lambda k, q: np.zeros(7), 100)
    assert record.violation.max() <= BOUND_TOLERANCE


# -- input checks --------------------------------------------------------------------------------------


def test_a_bad_configuration_or_null_space_velocity_is_refused():
    controller = make_controller("none")
    with pytest.raises(InputError, match=r"q must have shape \(7,\)"):
        controller.compute(np.zeros(6), 0.0, np.zeros(7))
    with pytest.raises(InputError, match=r"null_space_velocity must be finite; entries \[3\]"):
        controller.compute(Q_WORK, 0.0, np.array([0, 0, 0, np.inf, 0, 0, 0]))
    with pytest.raises(InputError, match="q must be finite"):
        controller.compute(np.full(7, np.nan), 0.0, np.zeros(7))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dt": 0.0}, "dt must be a positive"),
        ({"dt": -0.001}, "dt must be a positive"),
        ({"dt": float("nan")}, "dt must be a positive"),
        ({"kp": 0.0}, "kp must be > 0"),
        ({"kp": -5.0}, "kp must be > 0"),
        ({"kp": 1000.0}, r"kp \* dt < 1"),
        ({"kp": 250.0, "dt": 0.004}, r"kp \* dt < 1"),
        ({"kp": [100.0, 100.0, 100.0, 100.0, 100.0, 0.0]}, "kp must be > 0"),
        ({"self_motion_limit": 0.0}, "self_motion_limit must be > 0"),
        ({"self_motion_limit": [1, 1, 1, 1, 1, -1]}, "self_motion_limit must be > 0"),
    ],
)
def test_bad_gains_or_period_are_refused(kwargs, match):
    with pytest.raises(ConfigurationError, match=match):
        make_controller("none", **kwargs)


def test_non_finite_gains_are_refused():
    with pytest.raises(BfrGymError, match="kp must be finite"):
        make_controller("none", kp=float("nan"))


def test_kp_of_the_wrong_length_is_refused_with_a_message_that_names_it():
    with pytest.raises(BfrGymError, match="kp"):
        make_controller("none", kp=[100.0, 100.0, 100.0])


def test_a_non_finite_time_is_refused():
    controller = make_controller("none")
    with pytest.raises(BfrGymError):
        controller.compute(Q_WORK, float("nan"), np.zeros(7))


def test_path_from_starts_exactly_at_the_tcp():
    kin = Kinematics()
    path = path_from(kin, Q_WORK, np.array([1.0, 2.0, 0.0]), 0.1)
    controller = BoundedRedundancyController(kin, PathTiming(path, 0.1), FreeRegion("none"))
    np.testing.assert_allclose(controller.deviation(Q_WORK, 0.0)[0], np.zeros(6), atol=1e-12)


def test_with_gains_builds_the_controller_the_constructor_builds():
    built = make_controller(("ry",), (-0.2,), (0.2,), kp=50.0, self_motion_limit=0.5, lookahead=0.02)
    gains = built.inputs.gains
    again = BoundedRedundancyController.with_gains(built.kinematics, built.timing, built.region, gains, 0.02)
    qdot_n = np.full(7, 0.3)
    for t in (0.0, 0.5, 1.9):
        first, second = built.compute(Q_WORK, t, qdot_n), again.compute(Q_WORK, t, qdot_n)
        np.testing.assert_array_equal(first.joint_velocity, second.joint_velocity)
    np.testing.assert_array_equal(again.kp, np.full(6, 50.0))
    for field in built.inputs.task._fields:
        np.testing.assert_array_equal(getattr(built.inputs.task, field), getattr(again.inputs.task, field))
