"""Free axes, presets, bounds schedules and the validation of FreeRegion."""

import re

import numpy as np
import pytest

from bfr_gym.control import AXIS_NAMES, AXIS_PRESETS, ConstantBounds, FreeRegion, GoalShrinkingBounds, parse_axes
from bfr_gym.core.rotations import rotation_about
from bfr_gym.errors import BfrGymError, ConfigurationError
from bfr_gym.paths import LinePath


def bounds(lower, upper):
    return ConstantBounds(np.asarray(lower, dtype=float), np.asarray(upper, dtype=float))


# -- axes ---------------------------------------------------------------------------------------------


def test_presets_are_the_papers_three_cases():
    assert parse_axes("none") == ()
    assert parse_axes("ry") == ("ry",)
    assert parse_axes("full") == ("x", "z", "rx", "ry", "rz")
    assert set(AXIS_PRESETS) == {"none", "ry", "full"}


def test_axes_come_back_in_canonical_order():
    assert parse_axes(["rz", "x", "ry"]) == ("x", "ry", "rz")
    assert parse_axes(("y",)) == ("y",)
    assert parse_axes("z") == ("z",)
    assert parse_axes([]) == ()
    assert parse_axes(list(reversed(AXIS_NAMES))) == AXIS_NAMES


@pytest.mark.parametrize("bad", ["fulll", "X", "xy", "r_y", ""])
def test_unknown_preset_lists_presets_and_axis_names(bad):
    with pytest.raises(ConfigurationError) as info:
        parse_axes(bad)
    message = str(info.value)
    assert repr(bad) in message
    for name in (*AXIS_PRESETS, *AXIS_NAMES):
        assert repr(name) in message


@pytest.mark.parametrize("bad", [["x", "w"], ["full"], ["X"], ["ry", "r_z", "x"]])
def test_unknown_axis_name_lists_accepted_names(bad):
    with pytest.raises(ConfigurationError, match="accepted axis names") as info:
        parse_axes(bad)
    for name in AXIS_NAMES:
        assert repr(name) in str(info.value)


@pytest.mark.parametrize("bad", [["x", "x"], ["ry", "z", "ry"]])
def test_repeated_axis_is_refused(bad):
    with pytest.raises(ConfigurationError, match="twice"):
        parse_axes(bad)


def test_region_mask_indices_and_k():
    region = FreeRegion(["rz", "x"], bounds([-0.1, -0.2], [0.1, 0.2]))
    assert region.axes == ("x", "rz")
    np.testing.assert_array_equal(region.mask, [True, False, False, False, False, True])
    np.testing.assert_array_equal(region.indices, [0, 5])
    assert region.k == 2
    empty = FreeRegion("none")
    assert empty.k == 0 and not empty.mask.any()
    lower, upper = empty.bounds(0.5, 0.0)
    assert lower.shape == upper.shape == (0,)


def test_free_axes_need_bounds():
    with pytest.raises(ConfigurationError, match="need bounds"):
        FreeRegion("ry")


# -- bounds -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("lower", "upper"),
    [
        ([0.01], [0.1]),  # lower > 0: the path itself would be outside
        ([-0.1], [-0.01]),  # upper < 0
        ([0.2], [0.1]),  # lower > upper
        ([1e-12], [0.1]),
    ],
)
def test_impossible_bounds_are_refused(lower, upper):
    with pytest.raises(ConfigurationError, match=re.escape("lower <= 0 <= upper")):
        FreeRegion("x", bounds(lower, upper))


@pytest.mark.parametrize(
    ("lower", "upper"),
    [([np.nan], [0.1]), ([-0.1], [np.inf]), ([-0.1, -0.1], [0.1, 0.1]), ([], [])],
    ids=["nan", "inf", "too-long", "too-short"],
)
def test_non_finite_or_wrongly_sized_bounds_are_refused(lower, upper):
    with pytest.raises(BfrGymError, match="bound"):
        FreeRegion("x", bounds(lower, upper))


@pytest.mark.parametrize(("lower", "upper"), [([np.nan], [0.1]), ([-0.1, -0.1], [0.1, 0.1])], ids=["nan", "length"])
def test_non_finite_or_wrongly_sized_bounds_raise_the_documented_configuration_error(lower, upper):
    with pytest.raises(ConfigurationError):
        FreeRegion("x", bounds(lower, upper))


def test_zero_and_one_sided_bounds_are_allowed():
    region = FreeRegion(["x", "ry"], bounds([0.0, -0.3], [0.1, 0.0]))
    lower, upper = region.bounds(0.3, 1.0)
    np.testing.assert_array_equal(lower, [0.0, -0.3])
    np.testing.assert_array_equal(upper, [0.1, 0.0])


def test_schedule_checked_along_the_path_at_construction():
    def bad_late(s: float, t: float):
        return np.array([-0.1]), np.array([0.1 - 0.2 * s])  # upper < 0 after s = 0.5

    with pytest.raises(ConfigurationError, match="lower <= 0 <= upper"):
        FreeRegion("x", bad_late)


def test_time_dependent_schedule_checked_when_evaluated():
    def closing(s: float, t: float):
        return np.array([-0.1 + 0.2 * t]), np.array([0.1])  # lower > 0 after t = 0.5 s

    region = FreeRegion("x", closing)
    region.bounds(0.0, 0.4)
    with pytest.raises(ConfigurationError, match="lower <= 0 <= upper"):
        region.bounds(0.0, 0.6)


def test_goal_shrinking_bounds_follow_min_of_gain_distance_and_cap():
    path = LinePath([0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])
    schedule = GoalShrinkingBounds(path, np.array([-0.1, -0.4]), np.array([0.2, 0.3]), gain=2.0)
    for s in np.linspace(0.0, 1.0, 21):
        room = 2.0 * 0.5 * (1.0 - s)
        lower, upper = schedule(float(s), 0.0)
        np.testing.assert_allclose(lower, np.maximum([-0.1, -0.4], -room), atol=1e-15)
        np.testing.assert_allclose(upper, np.minimum([0.2, 0.3], room), atol=1e-15)
    np.testing.assert_array_equal(schedule(1.0, 0.0)[0], [0.0, 0.0])
    np.testing.assert_array_equal(schedule(1.0, 0.0)[1], [0.0, 0.0])
    np.testing.assert_array_equal(schedule(0.0, 0.0)[1], [0.2, 0.3])  # far from the goal: the caps
    region = FreeRegion(["y", "rz"], schedule)
    assert region.k == 2


# -- frames -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "frame",
    [np.diag([1.0, 1.0, -1.0]), 2.0 * np.eye(3), np.ones((3, 3)), rotation_about("z", 0.3) + 1e-6],
    ids=["reflection", "scaled", "singular", "not-orthonormal"],
)
def test_a_frame_that_is_not_a_rotation_is_refused(frame):
    with pytest.raises(ConfigurationError, match="rotation matrix"):
        FreeRegion("x", bounds([-0.1], [0.1]), frame=frame)


def test_a_frame_function_is_checked_along_the_path():
    def frame(s: float):
        return rotation_about("z", s) if s < 0.55 else np.diag([1.0, -1.0, 1.0])

    with pytest.raises(ConfigurationError, match="rotation matrix"):
        FreeRegion("x", bounds([-0.1], [0.1]), frame=frame)


def test_constant_and_path_dependent_frames():
    rotation = rotation_about("x", 0.4)
    region = FreeRegion("x", bounds([-0.1], [0.1]), frame=rotation)
    np.testing.assert_array_equal(region.frame(0.7), rotation)
    moving = FreeRegion("x", bounds([-0.1], [0.1]), frame=lambda s: rotation_about("z", s))
    np.testing.assert_allclose(moving.frame(0.25), rotation_about("z", 0.25))
    np.testing.assert_array_equal(FreeRegion("none").frame(0.5), np.eye(3))


@pytest.mark.parametrize(
    ("lower", "upper", "match"),
    [([-np.inf], [0.1], "finite"), ([-0.1, -0.1], [0.1, 0.1], "entries"), ([0.05], [0.1], "lower <= 0 <= upper")],
)
def test_a_schedule_that_samples_is_checked_at_once(lower, upper, match):
    with pytest.raises(ConfigurationError, match=match):
        FreeRegion(("x",), ConstantBounds(np.array(lower), np.array(upper)))
