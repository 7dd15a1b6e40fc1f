"""Property tests of the controller's Guarantee on the kinematic plant ``q += dt * qdot_c``.

Random configurations, free-axis subsets, asymmetric bounds (constant, shrinking linearly in time, shrinking
towards the goal), gains and null-space inputs from gentle to 1e3 rad/s bang-bang. Every run starts exactly
on the path. Runs are short (a few hundred steps) and hypothesis is derandomised so that CI is repeatable.

The guarantee's proviso -- away from singularities, bounds that move inwards slower than the joints let the tool
follow -- is checked at every step of the strict properties, and a run stops where it no longer holds: once
sigma_min(J) < SINGULAR_VALUE_THRESHOLD (where the damping starts), or once following the path and the bounds'
inward motion alone would need more than 70 % of some joint's speed limit (a path that runs the arm into its
stretched singularity, say). Separate properties check singular starts and that the controller's own report of
a violation is exact, with no proviso at all.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from bfr_gym.control import AXIS_NAMES, BoundedRedundancyController, ConstantBounds, FreeRegion, GoalShrinkingBounds
from bfr_gym.control.equations import joint_limit_avoidance
from bfr_gym.control.safety import CHECK_SLACK
from bfr_gym.core.linalg import SINGULAR_VALUE_THRESHOLD
from bfr_gym.core.rotations import quat_multiply
from bfr_gym.curves import ArcPath, OrientationProfile, SplinePath
from bfr_gym.paths import LinePath, Path, PathTiming, SmoothTiming
from bfr_gym.robot import ROBOT_NAMES, Kinematics
from bfr_gym.robot.catalog import load_robot
from bfr_gym.robot.lwr4 import position_limits
from tests.control.support import (
    BOUND_TOLERANCE,
    SPEED_TOLERANCE,
    LoopRecord,
    NullSpaceInput,
    path_from,
    run_loop,
    shared_kinematics,
    smallest_singular_value,
)

#: sigma_min(J) a start must have [m/rad].
START_SINGULAR_VALUE = 0.08

LOWER, UPPER = position_limits()
SLOW = [HealthCheck.too_slow, HealthCheck.filter_too_much]


def examples(count: int) -> settings:
    """Derandomised, so that CI is repeatable; each property was also run with 300 random examples when written."""
    return settings(max_examples=count, deadline=None, derandomize=True, suppress_health_check=SLOW, database=None)


# -- strategies --------------------------------------------------------------------------------------


@st.composite
def configurations(draw, min_singular_value: float = START_SINGULAR_VALUE):
    """Within 85 % of the joint limits: drawn joint by joint (shrinks well), or uniformly from a seed."""
    fractions = st.lists(st.floats(-0.85, 0.85), min_size=7, max_size=7).map(np.array)
    uniform = st.integers(0, 2**32 - 1).map(lambda seed: np.random.default_rng(seed).uniform(-0.85, 0.85, 7))
    q = draw(fractions | uniform) * UPPER
    assume(smallest_singular_value(shared_kinematics(), q) > min_singular_value)
    return q


directions = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 0.1)
free_axes = st.lists(st.sampled_from(AXIS_NAMES), min_size=1, max_size=6, unique=True)
#: One side of a bound [m, rad], wide enough for the path to lie inside eq. (12)'s dead-zone (at least
#: xbar / K_p <= 0.033 from each bound), so that the non-free directions track as eq. (6) does.
bound_sides = st.floats(0.04, 0.3)
#: Narrow sides, zero (one-sided regions) included: the start is then pulled inwards at up to xbar, which the
#: controller must give up before it slows the path; the bounds still hold (the tracking need not).
narrow_bound_sides = st.one_of(st.just(0.0), st.just(1e-4), st.floats(0.0, 0.04))
#: Any side, zero (one-sided regions) and tiny ones included: for checks that hold without the proviso.
any_bound_sides = st.one_of(st.just(0.0), st.just(1e-4), st.floats(0.0, 0.3))


@dataclass(frozen=True)
class NullSpace:
    """A recipe for qdot_n: kind, magnitude [rad/s] and a seed."""

    kind: str
    magnitude: float
    seed: int

    def build(self) -> NullSpaceInput:
        rng = np.random.default_rng(self.seed)
        constant = rng.normal(size=7)
        constant *= self.magnitude / np.linalg.norm(constant)
        if self.kind == "constant":
            return lambda k, q: constant
        if self.kind == "zero":
            return lambda k, q: np.zeros(7)
        if self.kind == "bang-bang":  # every joint at +-magnitude, signs redrawn every step
            return lambda k, q: self.magnitude * rng.choice([-1.0, 1.0], size=7)
        if self.kind == "alternating":  # the same vector with its sign flipped every step
            return lambda k, q: constant * (-1.0) ** k
        if self.kind == "random":
            return lambda k, q: self.magnitude * rng.normal(size=7)
        if self.kind == "limit-avoidance":  # eq. (13), strong
            return lambda k, q: joint_limit_avoidance(q, LOWER, UPPER, 0.5, self.magnitude)
        raise AssertionError(self.kind)


null_spaces = st.builds(
    NullSpace,
    kind=st.sampled_from(["constant", "zero", "bang-bang", "alternating", "random", "limit-avoidance"]),
    magnitude=st.sampled_from([0.3, 3.0, 30.0, 1e3]) | st.floats(0.01, 1e3),
    seed=st.integers(0, 2**31),
)
gains = st.fixed_dictionaries(
    {
        "kp": st.sampled_from([30.0, 100.0, 200.0]),
        "self_motion_limit": st.sampled_from([0.3, 1.0]),
        "dt": st.sampled_from([0.001, 0.002, 0.004]),
    }
)


# -- checks ------------------------------------------------------------------------------------------


#: Fraction of a joint's speed limit that following the path and the bounds may take for the proviso to hold.
FOLLOWING_SHARE = 0.7


def outside_the_proviso(controller: BoundedRedundancyController, inward_rates: float | np.ndarray):
    """``stop(k, q)`` for run_loop: True where the guarantee's proviso no longer holds (world task frame).

    ``inward_rates``: fastest inward motion of each free axis' bounds [m/s, rad/s], scalar or (k,).
    """
    kin = Kinematics(controller.kinematics.arm)
    free = controller.region.indices
    rates = np.broadcast_to(np.asarray(inward_rates, dtype=float), free.shape)

    def stop(k: int, q: np.ndarray) -> bool:
        kin.update(q)
        jacobian = kin.jacobian()
        if np.linalg.svd(jacobian, compute_uv=False)[-1] < SINGULAR_VALUE_THRESHOLD:
            return True
        pinv = np.linalg.pinv(jacobian)
        following = np.abs(pinv @ controller.timing.target(k * controller.dt)[3])
        following += np.abs(pinv[:, free]) @ rates
        return bool(np.any(following > FOLLOWING_SHARE * controller.velocity_limits))

    return stop


def check_commands(controller: BoundedRedundancyController, record: LoopRecord) -> None:
    qdot = record.joint_velocities
    assert np.all(np.isfinite(qdot)), "non-finite command"
    assert np.all(np.isfinite(record.deviation))
    assert np.all(np.abs(qdot) <= controller.velocity_limits + SPEED_TOLERANCE), np.abs(qdot).max(axis=0)


def check_bounds(controller: BoundedRedundancyController, record: LoopRecord) -> None:
    check_commands(controller, record)
    violation = record.violation
    worst = int(np.argmax(violation)) if violation.size else 0
    assert violation.max(initial=0.0) <= BOUND_TOLERANCE, (
        f"step {worst}: deviation {record.deviation[worst].round(6).tolist()} outside "
        f"[{record.bound_lower[worst].tolist()}, {record.bound_upper[worst].tolist()}] or the tracking tolerance"
    )


def check_guarantee(controller: BoundedRedundancyController, record: LoopRecord) -> None:
    """The bounds and, in the non-free directions, the tracking tolerance (``record.violation`` has both)."""
    check_bounds(controller, record)
    assert record.non_free_deviation <= controller.tracking_tolerance.max() + BOUND_TOLERANCE


def check_report(record: LoopRecord) -> None:
    """A full self-motion step never leaves the bounds; a scaled-back one reports exactly how far it does."""
    for step, violation in zip(record.steps, record.violation, strict=True):
        assert 0.0 <= step.self_motion_scale <= 1.0
        if step.self_motion_scale == 1.0:
            assert step.predicted_violation == 0.0
            assert violation <= CHECK_SLACK
        else:
            assert abs(violation - step.predicted_violation) <= 1e-12, (violation, step.predicted_violation)


def make_controller(q0, direction, length, speed, axes, schedule, gain) -> BoundedRedundancyController:
    kin = shared_kinematics()
    timing = PathTiming(path_from(kin, q0, np.array(direction), length), speed)
    return BoundedRedundancyController(kin, timing, FreeRegion(axes, schedule), **gain)


# -- the guarantee -----------------------------------------------------------------------------------


@examples(50)
@given(
    q0=configurations(),
    direction=directions,
    length=st.floats(0.02, 0.3),
    speed=st.floats(0.02, 0.2),
    axes=free_axes,
    data=st.data(),
    gain=gains,
    null_space=null_spaces,
)
def test_constant_asymmetric_bounds_are_never_left(q0, direction, length, speed, axes, data, gain, null_space):
    k = len(axes)
    lower = -np.array(data.draw(st.lists(bound_sides, min_size=k, max_size=k), label="lower"))
    upper = np.array(data.draw(st.lists(bound_sides, min_size=k, max_size=k), label="upper"))
    controller = make_controller(q0, direction, length, speed, axes, ConstantBounds(lower, upper), gain)
    stop = outside_the_proviso(controller, 0.0)
    assume(not stop(0, q0))
    record = run_loop(controller, q0, null_space.build(), 250, stop=stop)
    check_guarantee(controller, record)


@examples(50)
@given(
    q0=configurations(),
    direction=directions,
    length=st.floats(0.02, 0.3),
    speed=st.floats(0.02, 0.2),
    axes=free_axes,
    data=st.data(),
    gain=gains,
    null_space=null_spaces,
)
def test_narrow_and_one_sided_bounds_are_never_left(q0, direction, length, speed, axes, data, gain, null_space):
    k = len(axes)
    lower = -np.array(data.draw(st.lists(narrow_bound_sides, min_size=k, max_size=k), label="lower"))
    upper = np.array(data.draw(st.lists(narrow_bound_sides, min_size=k, max_size=k), label="upper"))
    controller = make_controller(q0, direction, length, speed, axes, ConstantBounds(lower, upper), gain)
    stop = outside_the_proviso(controller, 0.0)
    assume(not stop(0, q0))
    record = run_loop(controller, q0, null_space.build(), 250, stop=stop)
    check_bounds(controller, record)


@dataclass(frozen=True)
class LinearlyShrinking:
    """Bounds that move inwards at constant rates [m/s, rad/s] until they reach zero, then stay there."""

    lower: np.ndarray
    upper: np.ndarray
    rate_lower: np.ndarray
    rate_upper: np.ndarray

    def __call__(self, s: float, t: float) -> tuple[np.ndarray, np.ndarray]:
        return np.minimum(0.0, self.lower + self.rate_lower * t), np.maximum(0.0, self.upper - self.rate_upper * t)


@examples(30)
@given(
    q0=configurations(),
    direction=directions,
    length=st.floats(0.02, 0.3),
    speed=st.floats(0.02, 0.15),
    axes=free_axes,
    data=st.data(),
    null_space=null_spaces,
)
def test_bounds_shrinking_in_time_are_never_left(q0, direction, length, speed, axes, data, null_space):
    k = len(axes)
    sides = st.lists(st.floats(0.04, 0.15), min_size=k, max_size=k)
    rates = st.lists(st.sampled_from([0.0, 0.3]) | st.floats(0.0, 0.3), min_size=k, max_size=k)
    schedule = LinearlyShrinking(
        -np.array(data.draw(sides, label="lower")),
        np.array(data.draw(sides, label="upper")),
        np.array(data.draw(rates, label="rate_lower")),
        np.array(data.draw(rates, label="rate_upper")),
    )
    controller = make_controller(q0, direction, length, speed, axes, schedule, {})
    stop = outside_the_proviso(controller, np.maximum(schedule.rate_lower, schedule.rate_upper))
    assume(not stop(0, q0))
    record = run_loop(controller, q0, null_space.build(), 300, stop=stop)
    check_guarantee(controller, record)


@examples(40)
@given(
    q0=configurations(),
    direction=directions,
    length=st.floats(0.04, 0.08),
    speed=st.floats(0.1, 0.15),
    axes=free_axes,
    data=st.data(),
    null_space=null_spaces,
)
def test_goal_shrinking_bounds_are_never_left_and_the_goal_is_reached(
    q0, direction, length, speed, axes, data, null_space
):
    """The paper's bounds min(gain ||p(s) - p(1)||, cap): they reach zero at the goal at rate gain * speed."""
    k = len(axes)
    caps = st.lists(st.floats(0.04, 0.2), min_size=k, max_size=k)
    gain_per_metre = data.draw(st.floats(1.0, 2.0), label="gain")
    kin = shared_kinematics()
    path = path_from(kin, q0, np.array(direction), length)
    schedule = GoalShrinkingBounds(
        path,
        -np.array(data.draw(caps, label="lower_cap")),
        np.array(data.draw(caps, label="upper_cap")),
        gain_per_metre,
    )
    timing = PathTiming(path, speed)
    controller = BoundedRedundancyController(kin, timing, FreeRegion(axes, schedule))
    steps = round(timing.duration / controller.dt) + 100
    stop = outside_the_proviso(controller, gain_per_metre * speed)
    assume(not stop(0, q0))
    record = run_loop(controller, q0, null_space.build(), steps, stop=stop)
    check_guarantee(controller, record)
    if len(record.steps) == steps:  # the run reached the end: the region has closed, the goal is held
        np.testing.assert_array_equal(record.bound_lower[-1], np.zeros(6))
        np.testing.assert_array_equal(record.bound_upper[-1], np.zeros(6))
        assert np.abs(record.deviation[-1]).max() <= BOUND_TOLERANCE


# -- singular starts ------------------------------------------------------------------------------------


@st.composite
def singular_configurations(draw):
    """Upright (q = 0), stretched elbow (q4 = 0), or aligned axes (q2 = q4 = q6 = 0)."""
    kind = draw(st.sampled_from(["upright", "stretched", "aligned"]))
    q = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7)))
    if kind == "upright":
        q[:] = 0.0
    elif kind == "stretched":
        q[3] = 0.0
    else:
        q[[1, 3, 5]] = 0.0
    return q


@examples(30)
@given(
    q0=singular_configurations(),
    direction=directions,
    axes=free_axes,
    data=st.data(),
    null_space=null_spaces,
)
def test_singular_starts_give_finite_commands_within_limits_and_report_violations(
    q0, direction, axes, data, null_space
):
    assert smallest_singular_value(shared_kinematics(), q0) < 1e-9
    k = len(axes)
    lower = -np.array(data.draw(st.lists(any_bound_sides, min_size=k, max_size=k), label="lower"))
    upper = np.array(data.draw(st.lists(any_bound_sides, min_size=k, max_size=k), label="upper"))
    controller = make_controller(q0, direction, 0.1, 0.1, axes, ConstantBounds(lower, upper), {})
    record = run_loop(controller, q0, null_space.build(), 150)
    check_commands(controller, record)
    check_report(record)


# -- the violation report --------------------------------------------------------------------------------


@examples(40)
@given(
    q0=configurations(min_singular_value=0.0),
    direction=directions,
    speed=st.floats(0.05, 1.0),
    axes=free_axes,
    data=st.data(),
    null_space=null_spaces,
)
def test_predicted_violation_is_the_violation_that_the_step_causes(q0, direction, speed, axes, data, null_space):
    """Even where the proviso fails (fast paths, bounds closing at up to 3 m/s or rad/s, near-singular starts):
    a full self-motion step never leaves the bounds, and a scaled one reports exactly how far it does."""
    k = len(axes)
    sides = st.lists(any_bound_sides.map(lambda side: min(side, 0.1)), min_size=k, max_size=k)
    rates = st.lists(st.floats(0.0, 3.0), min_size=k, max_size=k)
    schedule = LinearlyShrinking(
        -np.array(data.draw(sides, label="lower")),
        np.array(data.draw(sides, label="upper")),
        np.array(data.draw(rates, label="rate_lower")),
        np.array(data.draw(rates, label="rate_upper")),
    )
    controller = make_controller(q0, direction, 0.3, speed, axes, schedule, {})
    record = run_loop(controller, q0, null_space.build(), 150)
    check_commands(controller, record)
    check_report(record)


# -- every path type ---------------------------------------------------------------------------------


@st.composite
def curved_tasks(draw, q0, kin):
    """A line, an arc or a spline from the TCP pose of ``q0`` (turning the tool by up to 0.3 rad per axis for
    arcs and splines), travelled at constant speed or with a trapezoidal speed profile."""
    kin.update(q0)
    start, quat = kin.position(), kin.quaternion()
    offsets = (
        st.lists(st.floats(-0.12, 0.12), min_size=3, max_size=3)
        .map(np.array)
        .filter(lambda v: np.linalg.norm(v) > 0.03)
    )
    kind = draw(st.sampled_from(["line", "arc", "spline"]), label="kind")
    turn = np.array(draw(st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3), label="turn"))
    angle = np.linalg.norm(turn)
    end_quat = quat_multiply(quat, np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * turn / max(angle, 1e-12)]))
    orientation = OrientationProfile([quat, end_quat], smooth=draw(st.booleans(), label="smooth"))
    first, second = draw(offsets, label="via"), draw(offsets, label="end")
    assume(np.linalg.norm(second - first) > 0.03)
    if kind == "line":
        path: Path = LinePath(start, start + first, quat)
    elif kind == "arc":
        assume(np.linalg.norm(np.cross(first, second)) > 1e-3)
        path = ArcPath(start, start + first, start + second, orientation)
    else:
        path = SplinePath([start, start + first, start + second], orientation)
    speed = draw(st.floats(0.02, 0.15), label="speed")
    if draw(st.booleans(), label="smooth timing"):
        return SmoothTiming(path, speed, draw(st.floats(0.1, 2.0), label="acceleration"))
    return PathTiming(path, speed)


@examples(40)
@given(q0=configurations(), axes=free_axes, data=st.data(), null_space=null_spaces)
def test_every_path_type_keeps_its_bounds(q0, axes, data, null_space):
    """Lines, arcs and splines with orientation profiles and either timing, constant or goal-shrinking bounds."""
    check_path_task(shared_kinematics(), q0, axes, data, null_space)


@cache
def robot_kinematics(name: str) -> Kinematics:
    return Kinematics(load_robot(name))


@examples(30)
@given(
    robot=st.sampled_from(ROBOT_NAMES),
    fractions=st.lists(st.floats(-0.85, 0.85), min_size=7, max_size=7).map(np.array),
    axes=free_axes,
    data=st.data(),
    null_space=null_spaces,
)
def test_every_robot_keeps_its_bounds_on_every_path_type(robot, fractions, axes, data, null_space):
    """The same on each shipped robot, from configurations within 85 % of its (possibly asymmetric) range."""
    kin = robot_kinematics(robot)
    lower, upper = kin.position_limits()
    q0 = 0.5 * (lower + upper) + fractions * 0.5 * (upper - lower)
    assume(smallest_singular_value(kin, q0) > START_SINGULAR_VALUE)
    check_path_task(kin, q0, axes, data, null_space)


def check_path_task(kin: Kinematics, q0: np.ndarray, axes, data, null_space: NullSpace) -> None:
    timing = data.draw(curved_tasks(q0, kin), label="timing")
    k = len(axes)
    caps = st.lists(st.floats(0.04, 0.2), min_size=k, max_size=k)
    lower, upper = -np.array(data.draw(caps, label="lower")), np.array(data.draw(caps, label="upper"))
    shrink = data.draw(st.booleans(), label="shrink")
    schedule = GoalShrinkingBounds(timing.path, lower, upper) if shrink else ConstantBounds(lower, upper)
    controller = BoundedRedundancyController(kin, timing, FreeRegion(axes, schedule))
    steps = min(round(timing.duration / controller.dt) + 50, 400)
    fastest = np.abs(timing.sample(np.arange(steps) * controller.dt)[3][:, :3]).max()  # the bounds close as fast
    stop = outside_the_proviso(controller, 2.0 * np.sqrt(3) * fastest if shrink else 0.0)
    assume(not stop(0, q0))
    record = run_loop(controller, q0, null_space.build(), steps, stop=stop)
    check_guarantee(controller, record)
