"""The compiled control step (bfr_gym.control.step) against the numpy oracle, and its scratch memory."""

import gc
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bfr_gym.control import BoundedRedundancyController, ConstantBounds, FreeRegion, GoalShrinkingBounds, loop, step
from bfr_gym.control.inputs import workspace
from bfr_gym.control.region import AXIS_NAMES
from bfr_gym.core.linalg import SINGULAR_VALUE_THRESHOLD
from bfr_gym.paths import LinePath, PathTiming
from bfr_gym.robot import Kinematics
from bfr_gym.robot.lwr4 import position_limits
from tests.control.oracle import ReferenceController

#: Agreement required away from singularities (sigma_min >= the damping threshold) ...
EQUIVALENCE = 1e-12
#: ... and inside the damped region, where J^# is ~1/(2 lambda) large and both are only as exact as that allows.
DAMPED_EQUIVALENCE = 1e-10


def random_q(rng, fraction=1.0):
    lower, upper = position_limits()
    return rng.uniform(fraction * lower, fraction * upper)


def controller_pair(rng, axes, shrink):
    """Compiled and oracle controllers on the same random line that starts at a random configuration."""
    kinematics = Kinematics()
    q0 = random_q(rng, 0.8)
    kinematics.update(q0)
    start = kinematics.position()
    direction = rng.normal(size=3)
    path = LinePath(
        start, start + rng.uniform(0.1, 0.6) * direction / np.linalg.norm(direction), kinematics.quaternion()
    )
    timing = PathTiming(path, rng.uniform(0.05, 0.3))
    caps = rng.uniform(0.01, 0.5, size=(2, len(axes))) * np.array([[-1.0], [1.0]])
    bounds = GoalShrinkingBounds(path, caps[0], caps[1]) if shrink else ConstantBounds(caps[0], caps[1])
    frame = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    frame *= np.sign(np.linalg.det(frame))
    region = FreeRegion(axes, bounds if axes else None, frame)
    kwargs = {"kp": rng.uniform(20, 200), "self_motion_limit": rng.uniform(0.1, 2.0)}
    compiled = BoundedRedundancyController(kinematics, timing, region, **kwargs)
    reference = ReferenceController(Kinematics(), timing, region, **kwargs)
    return compiled, reference, q0, timing.duration


@settings(max_examples=25, deadline=None, derandomize=True, database=None)  # the same examples in every CI run
@given(
    seed=st.integers(0, 2**32 - 1),
    axes=st.lists(st.sampled_from(AXIS_NAMES), unique=True),
    shrink=st.booleans(),
    magnitude=st.sampled_from([0.0, 0.5, 5.0, 1e3]),
)
def test_compute_and_deviation_equal_the_reference(seed, axes, shrink, magnitude):
    rng = np.random.default_rng(seed)
    compiled, reference, q, duration = controller_pair(rng, axes, shrink)
    for _ in range(30):  # along a short closed loop, so the deviations and branches vary
        t = float(rng.uniform(0.0, 1.2 * duration))
        qdot_n = magnitude * rng.normal(size=7)
        a, b = reference.compute(q, t, qdot_n), compiled.compute(q, t, qdot_n)
        reference.kinematics.update(q)
        singular_values = np.linalg.svd(reference.kinematics.jacobian(), compute_uv=False)
        damped = singular_values[-1] < SINGULAR_VALUE_THRESHOLD
        # Relative to the command's size: near the velocity limits a Newton-corrected step divides round-off
        # in the predicted pose (~1e-15 m) by dt, which reaches 1e-12 at speeds of ~2 rad/s; and relative to
        # the kept self-motion, whose huge entries (|qdot_n| ~ 1e3 rad/s) mostly cancel in the projection.
        # Two ways of applying J^+ differ by about eps * cond(J) per unit: 1e-12 up to cond(J) = 25, then in proportion
        # (seed 2663 at cond 44 differs by 1.04e-12, on this code and on that before the tracking tolerance alike).
        size = max(1.0, np.abs(a.joint_velocity).max(), a.self_motion_scale * np.abs(qdot_n).max())
        size *= max(1.0, singular_values[0] / singular_values[-1] / 25.0)
        tolerance = (DAMPED_EQUIVALENCE if damped else EQUIVALENCE) * size
        np.testing.assert_allclose(b.joint_velocity, a.joint_velocity, atol=tolerance, rtol=0)
        for field in ("error", "bound_lower", "bound_upper"):
            np.testing.assert_allclose(getattr(b, field), getattr(a, field), atol=EQUIVALENCE, rtol=0)
        assert b.progress == a.progress and b.limit_reached == a.limit_reached
        assert b.self_motion_scale == pytest.approx(a.self_motion_scale, abs=tolerance)
        assert b.task_velocity_limited == a.task_velocity_limited
        assert b.predicted_violation == pytest.approx(a.predicted_violation, abs=tolerance)
        for x, y in zip(compiled.deviation(q, t), reference.deviation(q, t), strict=True):
            np.testing.assert_allclose(x, y, atol=EQUIVALENCE, rtol=0)
        q = q + compiled.dt * a.joint_velocity


def test_kinematics_cache_never_serves_a_stale_pose():
    """One workspace over many configurations and times gives what a fresh workspace gives every call."""
    rng = np.random.default_rng(11)
    compiled, _, q0, duration = controller_pair(rng, ["x", "ry"], shrink=True)
    configurations = [q0, q0 + 1e-3, q0.copy(), q0 - 2e-3]
    for i in range(40):
        q, t = configurations[i % 4] if i % 5 else random_q(rng, 0.5), float(rng.uniform(0, duration))
        inputs = compiled.inputs_for(round(t / compiled.dt), 2)
        inputs = inputs._replace(task=inputs.task._replace(first=0))  # compute() reads rows 0 and 1
        qdot_n = rng.normal(size=7)
        cached = step.compute(q, qdot_n, inputs)
        fresh = step.compute(q, qdot_n, inputs._replace(work=workspace()))
        for a, b in zip(cached, fresh, strict=True):
            np.testing.assert_array_equal(a, b)
        for a, b in zip(loop.deviation(q, inputs), loop.deviation(q, inputs._replace(work=workspace())), strict=True):
            np.testing.assert_array_equal(a, b)


def test_kernels_borrow_inputs_without_changing_their_ownership():
    """The kernels work on borrowed (owner-less) views of their inputs: Python's references to the inputs are
    untouched, and what they return is fresh memory that outlives the inputs."""
    rng = np.random.default_rng(12)
    compiled, _, q0, _ = controller_pair(rng, ["y", "rz"], shrink=True)
    inputs = compiled.inputs
    arrays = [*inputs.robot, *inputs.gains[:3], *(a for a in inputs.task if isinstance(a, np.ndarray)), inputs.work]
    qdot_n = rng.normal(size=7)
    counts: list[int] = []
    for _ in range(6):  # an unbalanced reference count would drift with every call
        q, qdot_c, *_ = loop.advance_kinematic(q0, 0, qdot_n, 20, 1e-5, inputs)
        command = step.compute(q0, qdot_n, inputs)
        counts.append(sum(sys.getrefcount(a) for a in arrays))
    assert len(set(counts[1:])) == 1
    for output in (q, qdot_c, *(c for c in command if isinstance(c, np.ndarray))):
        assert not any(np.shares_memory(output, a) for a in (q0, qdot_n, *arrays))
    expected = [np.array(c) for c in command]
    work = inputs.work
    del arrays, compiled, inputs
    gc.collect()
    work[:] = np.nan  # whatever the scratch array holds now, the returned arrays keep their values
    for a, b in zip(command, expected, strict=True):
        np.testing.assert_array_equal(a, b)
