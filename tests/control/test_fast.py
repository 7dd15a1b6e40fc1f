"""The compiled twin (bfr_gym.control.fast) against the reference implementation and pinocchio."""

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bfr_gym.control import BoundedRedundancyController, ConstantBounds, FreeRegion, GoalShrinkingBounds, fast
from bfr_gym.control.linalg import SINGULAR_VALUE_THRESHOLD, damped_pseudo_inverse
from bfr_gym.control.region import AXIS_NAMES
from bfr_gym.errors import ConfigurationError
from bfr_gym.paths import LinePath, PathTiming
from bfr_gym.robot import Kinematics
from bfr_gym.robot.ik import solve_ik
from bfr_gym.robot.lwr4 import FLANGE_OFFSET, position_limits

#: Agreement required away from singularities (sigma_min >= the damping threshold) ...
EQUIVALENCE = 1e-12
#: ... and inside the damped region, where J^# is ~1/(2 lambda) large and both are only as exact as that allows.
DAMPED_EQUIVALENCE = 1e-10


def random_q(rng, fraction=1.0):
    lower, upper = position_limits()
    return rng.uniform(fraction * lower, fraction * upper)


@pytest.mark.parametrize("tool_length", [0.0, 0.12, 0.4])
def test_kinematics_match_pinocchio(tool_length):
    kinematics = Kinematics(tool_length)
    chain = fast.chain(FLANGE_OFFSET + tool_length)
    rng = np.random.default_rng(1)
    for _ in range(100):
        q = random_q(rng)
        kinematics.update(q)
        p, rotation, joints, axes = fast.forward_kinematics(q, chain)
        np.testing.assert_allclose(p, kinematics.position(), atol=EQUIVALENCE, rtol=0)
        np.testing.assert_allclose(rotation, kinematics.rotation(), atol=EQUIVALENCE, rtol=0)
        np.testing.assert_allclose(fast.tcp_jacobian(p, joints, axes), kinematics.jacobian(), atol=EQUIVALENCE, rtol=0)


def test_pseudo_inverse_matches_the_reference_also_at_singularities():
    kinematics = Kinematics()
    rng = np.random.default_rng(2)
    configurations = [random_q(rng) for _ in range(50)] + [np.zeros(7), np.array([0, 0, 0, 0.3, 0, 0, 0])]
    for q in configurations:
        kinematics.update(q)
        jacobian = kinematics.jacobian()
        for rows in (jacobian, jacobian[[1]], jacobian[[0, 2, 4]], jacobian[:0]):
            expected = damped_pseudo_inverse(rows)
            np.testing.assert_allclose(fast.damped_pseudo_inverse(np.ascontiguousarray(rows)), expected, atol=1e-10)


def controller_pair(rng, axes, shrink):
    """Fast and reference controllers on the same random line that starts at a random configuration."""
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
    reference = BoundedRedundancyController(Kinematics(), timing, region, implementation="reference", **kwargs)
    assert (compiled.implementation, reference.implementation) == ("fast", "reference")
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


def test_unsupported_tasks_fall_back_to_the_reference():
    kinematics = Kinematics()
    path = LinePath([0.5, 0.0, 0.5], [0.5, 0.3, 0.5], [0.0, 1.0, 0.0, 0.0])
    timing = PathTiming(path, 0.1)
    rotating = FreeRegion("ry", ConstantBounds(np.array([-0.1]), np.array([0.1])), frame=lambda s: np.eye(3))
    assert BoundedRedundancyController(kinematics, timing, rotating).implementation == "reference"

    def schedule(s, t):
        return np.array([-0.1]), np.array([0.1])

    custom = FreeRegion("ry", schedule)
    assert BoundedRedundancyController(kinematics, timing, custom).implementation == "reference"


def test_ik_matches_the_reference():
    kinematics = Kinematics()
    rng = np.random.default_rng(3)
    solved = 0
    for _ in range(20):
        target = random_q(rng, 0.7)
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


@pytest.mark.parametrize("env_id", ["bfr_gym/LineTracking-v1", "bfr_gym/RandomLine-v1"])
def test_env_rollouts_equal_with_either_implementation(env_id):
    envs = [gym.make(env_id, controller_implementation=name) for name in ("auto", "reference")]
    assert envs[0].unwrapped.controller is None
    rng = np.random.default_rng(4)
    observations = [env.reset(seed=7)[0] for env in envs]
    assert envs[0].unwrapped.controller.implementation == "fast"
    for _ in range(40):
        action = rng.uniform(-1, 1, 7).astype(np.float32)
        results = [env.step(action) for env in envs]
        (obs_a, reward_a, term_a, trunc_a, info_a), (obs_b, reward_b, term_b, trunc_b, info_b) = results
        np.testing.assert_allclose(obs_a, obs_b, atol=1e-6)
        assert reward_a == pytest.approx(reward_b, abs=1e-9)
        assert (term_a, trunc_a) == (term_b, trunc_b)
        np.testing.assert_allclose(info_a["deviation"], info_b["deviation"], atol=1e-9)
        if term_a or trunc_a:
            break
    del observations


def test_kinematics_cache_never_serves_a_stale_pose():
    """One workspace over many configurations and times gives what a fresh workspace gives every call."""
    rng = np.random.default_rng(11)
    compiled, _, q0, duration = controller_pair(rng, ["x", "ry"], shrink=True)
    chain, limits, gains, task, frame_t, caps, free, constrained, work = compiled.packed
    arrays = (chain, limits, gains, task, frame_t, caps, free, constrained)
    configurations = [q0, q0 + 1e-3, q0.copy(), q0 - 2e-3]
    for i in range(40):
        q, t = configurations[i % 4] if i % 5 else random_q(rng, 0.5), float(rng.uniform(0, duration))
        qdot_n = rng.normal(size=7)
        cached = fast.compute(q, t, qdot_n, *arrays, work)
        fresh = fast.compute(q, t, qdot_n, *arrays, fast.workspace())
        for a, b in zip(cached, fresh, strict=True):
            np.testing.assert_array_equal(a, b)
        for a, b in zip(
            fast.deviation(q, t, chain, task, frame_t, caps, free, work),
            fast.deviation(q, t, chain, task, frame_t, caps, free, fast.workspace()),
            strict=True,
        ):
            np.testing.assert_array_equal(a, b)


def test_kernels_borrow_inputs_without_changing_their_ownership():
    """The kernels work on borrowed (owner-less) views of their inputs: Python's references to the inputs are
    untouched, and what they return is fresh memory that outlives the inputs."""
    import gc
    import sys

    rng = np.random.default_rng(12)
    compiled, _, q0, _ = controller_pair(rng, ["y", "rz"], shrink=True)
    arrays = list(compiled.packed)
    qdot_n = rng.normal(size=7)
    counts: list[int] = []
    for _ in range(6):  # an unbalanced reference count would drift with every call
        q, qdot_c, *_ = fast.advance_kinematic(q0, 0, qdot_n, 20, 1e-5, *arrays)
        command = fast.compute(q0, 0.1, qdot_n, *arrays)
        counts.append(sum(sys.getrefcount(a) for a in arrays))
    assert len(set(counts[1:])) == 1
    for output in (q, qdot_c, *(c for c in command if isinstance(c, np.ndarray))):
        assert not any(np.shares_memory(output, a) for a in (q0, qdot_n, *arrays))
    expected = [np.array(c) for c in command]
    work = arrays[-1]
    del arrays, compiled
    gc.collect()
    work[:] = np.nan  # whatever the scratch array holds now, the returned arrays keep their values
    for a, b in zip(command, expected, strict=True):
        np.testing.assert_array_equal(a, b)
