"""Arcs, splines, orientation profiles and the smooth timing: geometry, derivatives and the speed profile."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bfr_gym.core.rotations import matrix_from_quat, quat_log, quat_multiply
from bfr_gym.curves import ArcPath, OrientationProfile, SplinePath
from bfr_gym.errors import ConfigurationError
from bfr_gym.paths import LinePath, Path, PathTiming, SmoothTiming

DOWN = np.array([0.0, 1.0, 0.0, 0.0])
EXAMPLES = settings(max_examples=30, deadline=None, derandomize=True, database=None)


def _tilted(q, rotation_vector):
    angle = np.linalg.norm(rotation_vector)
    turn = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * rotation_vector / max(angle, 1e-12)])
    return quat_multiply(q, turn)


def paths():
    orientation = OrientationProfile([DOWN, _tilted(DOWN, np.array([0.3, -0.2, 0.4]))])
    keys = OrientationProfile([DOWN, _tilted(DOWN, np.array([0.2, 0.0, 0.0])), DOWN], smooth=False)
    return [
        LinePath([0.4, -0.2, 0.4], [0.4, 0.2, 0.5], DOWN),
        ArcPath([0.5, 0.0, 0.4], [0.35, 0.35, 0.45], [0.0, 0.5, 0.4], orientation),
        SplinePath([[0.5, -0.2, 0.3], [0.45, 0.0, 0.45], [0.5, 0.2, 0.35], [0.3, 0.35, 0.4]], keys),
    ]


@pytest.mark.parametrize("path", paths(), ids=["line", "arc", "spline"])
def test_derivative_is_the_rate_of_the_pose_along_s(path: Path):
    s = np.linspace(0.01, 0.99, 50)
    h = 1e-6
    position, _, derivative = path.sample(s)
    ahead, behind = path.sample(s + h), path.sample(s - h)
    np.testing.assert_allclose((ahead[0] - behind[0]) / (2 * h), derivative[:, :3], atol=1e-6)
    for i in range(s.size):  # world angular rate: 2 log(Q(s + h) Q(s - h)^-1) / 2h
        conjugate = behind[1][i] * np.array([1, -1, -1, -1])
        rate = 2 * quat_log(quat_multiply(ahead[1][i], conjugate)) / (2 * h)
        np.testing.assert_allclose(rate, derivative[i, 3:], atol=1e-5)
    assert isinstance(path, Path)
    np.testing.assert_allclose(path.distance_to_end(s), np.linalg.norm(position - path.position(1.0), axis=1))


@pytest.mark.parametrize("path", paths()[1:], ids=["arc", "spline"])
def test_a_curves_positions_and_distances_are_its_samples_bit_for_bit(path):
    """The position-only sampling that the bound schedule uses changes no rollout."""
    s = np.linspace(0.0, 1.0, 37)
    position = path.sample(s)[0]
    assert np.array_equal(path.positions(s), position)
    assert np.array_equal(path.distance_to_end(s), np.linalg.norm(position - path.sample(np.ones(1))[0], axis=1))


def test_the_arc_and_the_spline_pass_through_their_points():
    _, arc, spline = paths()
    np.testing.assert_allclose(arc.position(0.0), arc.start, atol=1e-12)
    np.testing.assert_allclose(arc.position(1.0), arc.end, atol=1e-12)
    radius = np.linalg.norm(arc.sample(np.linspace(0, 1, 9))[0] - arc.sample(np.array([0.5]))[0], axis=1)
    assert radius.max() < 2 * np.linalg.norm(arc.end - arc.start)
    centre_distances = [np.linalg.norm(p - arc._frame[:3]) for p in (arc.start, arc.via, arc.end)]
    np.testing.assert_allclose(centre_distances, arc._frame[9], rtol=1e-12)
    np.testing.assert_allclose(spline.sample(spline._knots)[0], spline.points, atol=1e-12)
    chords = np.linalg.norm(np.diff(spline.points, axis=0), axis=1).sum()
    assert chords <= spline.length < 1.2 * chords


def test_orientation_profiles_meet_their_keys_and_smooth_ones_start_and_stop_turning():
    keys = [DOWN, _tilted(DOWN, np.array([0.0, 0.5, 0.0])), _tilted(DOWN, np.array([0.3, 0.0, 0.2]))]
    for smooth in (True, False):
        profile = OrientationProfile(keys, [0.0, 0.3, 1.0], smooth=smooth)
        quats, rates = profile.sample(np.array([0.0, 0.3, 1.0]))
        for q, key in zip(quats, keys, strict=True):
            assert abs(abs(q @ key) - 1.0) < 1e-12
        if smooth:
            np.testing.assert_allclose(rates, 0.0, atol=1e-12)
        else:
            rotation = matrix_from_quat(keys[0]) @ (2 * quat_log(quat_multiply(keys[0] * [1, -1, -1, -1], keys[1])))
            np.testing.assert_allclose(rates[0], rotation / 0.3, atol=1e-12)


def test_bad_curves_are_refused():
    with pytest.raises(ConfigurationError, match="not on one line"):
        ArcPath([0, 0, 0.4], [0.1, 0, 0.4], [0.2, 0, 0.4], OrientationProfile([DOWN]))
    with pytest.raises(ConfigurationError, match="1 mm apart"):
        SplinePath([[0, 0, 0.4], [0, 0, 0.4]], OrientationProfile([DOWN]))
    with pytest.raises(ConfigurationError, match="knots must increase"):
        OrientationProfile([DOWN, DOWN], [0.0, 0.5])
    with pytest.raises(ConfigurationError, match="acceleration"):
        SmoothTiming(paths()[0], 0.1, 0.0)


@EXAMPLES
@given(
    index=st.integers(0, 2), speed=st.floats(0.02, 0.3), acceleration=st.floats(0.05, 3.0), dt=st.sampled_from([1e-3])
)
def test_smooth_timing_keeps_its_speed_and_acceleration_and_ends_at_rest(index, speed, acceleration, dt):
    path = paths()[index]
    timing = SmoothTiming(path, speed, acceleration)
    times = np.arange(-0.01, timing.duration + 0.05, dt)
    s, position, _, velocity = timing.sample(times)
    assert s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) >= 0.0)
    along = s * path.length  # distance along the path as s measures it
    rate = np.diff(along) / dt
    assert rate.max() <= speed * (1 + 1e-9) + 1e-12
    assert np.abs(np.diff(rate) / dt).max() <= acceleration * (1 + 1e-6) + 1e-9
    np.testing.assert_allclose(np.diff(position, axis=0) / dt, 0.5 * (velocity[1:, :3] + velocity[:-1, :3]), atol=2e-3)
    np.testing.assert_array_equal(velocity[times >= timing.duration], 0.0)
    assert timing.target(timing.duration)[0] == 1.0


def test_constant_speed_timing_is_the_old_one_for_lines():
    path = paths()[0]
    timing = PathTiming(path, 0.1)
    s, position, quat, velocity = timing.target(1.0)
    assert s == pytest.approx(1.0 / timing.duration)
    np.testing.assert_array_equal(velocity[:3], (path.end - path.start) / timing.duration)
    del position, quat
