"""LinePath and PathTiming: validation, geometry and timing."""

import numpy as np
import pytest

from bfr_gym.errors import BfrGymError, ConfigurationError, InputError
from bfr_gym.paths import LinePath, Path, PathTiming, SmoothTiming

DOWN = np.array([0.0, 0.0, 1.0, 0.0])  # (w, x, y, z): half a turn about y


def line(start=(0.25, -0.5, 0.4), end=(0.25, 0.5, 0.4), quat=DOWN):
    return LinePath(np.array(start), np.array(end), np.array(quat))


def test_line_geometry():
    path = line()
    assert isinstance(path, Path)
    assert path.length == pytest.approx(1.0)
    np.testing.assert_allclose(path.position(0.0), [0.25, -0.5, 0.4])
    np.testing.assert_allclose(path.position(1.0), [0.25, 0.5, 0.4])
    np.testing.assert_allclose(path.position(0.25), [0.25, -0.25, 0.4])
    np.testing.assert_array_equal(path.derivative(0.7), [0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    for s in (0.0, 0.3, 1.0):
        np.testing.assert_array_equal(path.quaternion(s), DOWN)


def test_derivative_is_the_finite_difference_of_the_position():
    path = line(start=(0.1, 0.2, 0.3), end=(-0.2, 0.4, 0.9))
    h = 1e-6
    numeric = (path.position(0.5 + h) - path.position(0.5 - h)) / (2 * h)
    np.testing.assert_allclose(path.derivative(0.5)[:3], numeric, rtol=1e-8)


def test_nearly_unit_quaternions_are_normalised():
    path = line(quat=(1.0 + 5e-7, 0.0, 0.0, 0.0))
    assert np.linalg.norm(path.quat) == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"quat": (1.0, 0.0, 0.0, 0.01)}, ConfigurationError, "unit quaternion"),
        ({"quat": (0.0, 0.0, 0.0, 0.0)}, ConfigurationError, "unit quaternion"),
        ({"quat": (0.5, 0.5, 0.5)}, InputError, r"quat must have shape \(4,\)"),
        ({"end": (0.25, -0.5, 0.4)}, ConfigurationError, "at least 1 mm apart"),
        ({"end": (0.25, -0.5 + 0.0009, 0.4)}, ConfigurationError, "at least 1 mm apart"),
        ({"start": (0.0, 0.0)}, InputError, r"start must have shape \(3,\)"),
        ({"end": (0.0, np.nan, 0.0)}, InputError, r"end must be finite; entries \[1\]"),
        ({"start": (np.inf, 0.0, 0.0)}, InputError, "start must be finite"),
    ],
)
def test_line_validation(kwargs, error, match):
    with pytest.raises(error, match=match):
        line(**kwargs)


def test_a_line_exactly_1_mm_long_is_accepted():
    assert line(end=(0.25, -0.499, 0.4)).length == pytest.approx(1e-3)


@pytest.mark.parametrize("speed", [0.0, -0.1, float("nan"), float("inf")])
def test_timing_needs_a_positive_finite_speed(speed):
    with pytest.raises(ConfigurationError, match="speed must be a positive finite number"):
        PathTiming(line(), speed)


def test_timing_duration_and_progress():
    timing = PathTiming(line(), 0.125)
    assert timing.duration == pytest.approx(8.0)
    assert timing.progress(-1.0) == 0.0
    assert timing.progress(0.0) == 0.0
    assert timing.progress(2.0) == pytest.approx(0.25)
    assert timing.progress(8.0) == 1.0
    assert timing.progress(100.0) == 1.0
    values = [timing.progress(t) for t in np.linspace(-1, 10, 500)]
    assert np.all(np.diff(values) >= 0.0)


def test_timing_target_moves_at_the_speed_then_holds_the_end():
    timing = PathTiming(line(), 0.125)
    s, position, quat, velocity = timing.target(2.0)
    assert s == pytest.approx(0.25)
    np.testing.assert_allclose(position, [0.25, -0.25, 0.4])
    np.testing.assert_array_equal(quat, DOWN)
    np.testing.assert_allclose(velocity, [0.0, 0.125, 0.0, 0.0, 0.0, 0.0])
    assert np.linalg.norm(velocity[:3]) == pytest.approx(timing.speed)
    # The velocity is the time derivative of the position while moving.
    h = 1e-4
    numeric = (timing.target(2.0 + h)[1] - timing.target(2.0 - h)[1]) / (2 * h)
    np.testing.assert_allclose(velocity[:3], numeric, atol=1e-9)
    for t in (8.0, 9.0):  # at and after the end: the end pose, at rest
        s, position, _, velocity = timing.target(t)
        assert s == 1.0
        np.testing.assert_allclose(position, [0.25, 0.5, 0.4])
        np.testing.assert_array_equal(velocity, np.zeros(6))
    s, position, _, velocity = timing.target(-0.5)  # before the start: the start pose, at rest
    assert s == 0.0
    np.testing.assert_allclose(position, [0.25, -0.5, 0.4])
    np.testing.assert_array_equal(velocity, np.zeros(6))


def test_errors_are_value_errors():
    with pytest.raises(ValueError):
        line(end=(0.25, -0.5, 0.4))
    assert issubclass(ConfigurationError, BfrGymError)


def test_a_line_does_not_change_when_the_callers_array_does():
    start = np.array([0.0, 0.0, 0.0])
    path = LinePath(start, np.array([1.0, 0.0, 0.0]), DOWN)
    start[0] = 5.0
    np.testing.assert_array_equal(path.start, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(path.position(1.0), path.end)


@pytest.mark.parametrize("timing_of", [lambda p: PathTiming(p, 0.125), lambda p: SmoothTiming(p, 0.125, 0.3)])
def test_sample_progress_is_the_s_that_sample_gives(timing_of):
    timing = timing_of(LinePath([0.25, -0.5, 0.4], [0.25, 0.5, 0.4], [0.0, 1.0, 0.0, 0.0]))
    times = np.linspace(-1.0, timing.duration + 1.0, 997)
    np.testing.assert_array_equal(timing.sample_progress(times), timing.sample(times)[0])  # bit for bit

