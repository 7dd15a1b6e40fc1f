"""bfr_gym/core/curve_math.py: the compiled curves against independent numpy references."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from bfr_gym.core import curve_math
from bfr_gym.core.rotations import quat_exp, quat_log, quat_multiply

EXAMPLES = settings(max_examples=40, deadline=None, derandomize=True, database=None)
points_strategy = st.integers(2, 6).flatmap(
    lambda m: arrays(np.float64, (m, 3), elements=st.floats(-0.8, 0.8, allow_nan=False))
)


def _natural_second_derivatives(knots: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The natural spline's second derivatives by a dense solve of its equations (the reference)."""
    m, h = len(knots), np.diff(knots)
    second = np.zeros((m, 3))
    if m > 2:
        system = np.diag(2.0 * (h[:-1] + h[1:])) + np.diag(h[1:-1], 1) + np.diag(h[1:-1], -1)
        slopes = np.diff(points, axis=0) / h[:, None]
        second[1:-1] = np.linalg.solve(system, 6.0 * np.diff(slopes, axis=0))
    return second


def _spline(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    knots, second = np.empty(len(points)), np.empty(points.shape)
    return knots, second, bool(curve_math.spline_set_up(np.ascontiguousarray(points), knots, second))


@EXAMPLES
@given(points=points_strategy)
def test_the_spline_interpolates_with_the_natural_second_derivatives(points):
    chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
    knots, second, ok = _spline(points)
    assert ok == bool(chords.min() >= curve_math.MIN_CHORD)
    if not ok:
        return
    np.testing.assert_allclose(knots, np.concatenate([[0.0], np.cumsum(chords)]) / chords.sum(), atol=1e-15)
    np.testing.assert_allclose(second, _natural_second_derivatives(knots, points), rtol=1e-9, atol=1e-9)
    positions, slopes = np.empty(points.shape), np.empty(points.shape)
    curve_math.spline_into(knots, points, second, knots, positions, slopes)
    np.testing.assert_allclose(positions, points, atol=1e-12)


@EXAMPLES
@given(points=points_strategy)
def test_the_spline_length_is_the_limit_of_its_polylines(points):
    knots, second, ok = _spline(points)
    if not ok or np.linalg.norm(np.diff(points, axis=0), axis=1).min() < 0.02:
        return
    polylines = []
    for n in (20_001, 40_001):  # short of the length by c / n^2: extrapolated to n -> infinity below
        s = np.linspace(0.0, 1.0, n)
        positions, slopes = np.empty((n, 3)), np.empty((n, 3))
        curve_math.spline_into(knots, points, second, s, positions, slopes)
        polylines.append(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum())
    speed = np.linalg.norm(slopes, axis=1)
    if speed.min() < 0.1 * speed.max():  # nearly stops and turns back: a kink in the integrand, see the docstring
        return
    polyline = (4.0 * polylines[1] - polylines[0]) / 3.0
    assert abs(curve_math.spline_length(knots, points, second) - polyline) < 1e-8 * polyline


def test_degenerate_arcs_are_reported():
    frame = np.empty(curve_math.ARC_FRAME_SIZE)
    a, b = np.array([0.5, 0.0, 0.4]), np.array([0.35, 0.35, 0.45])
    assert curve_math.arc_frame_into(a, b, np.array([0.0, 0.5, 0.4]), frame) == 0
    assert curve_math.arc_frame_into(a, 0.5 * (a + b), b, frame) == 1  # on one line
    tiny = np.array([[1e-4, 0.0, 0.0], [0.0, 2e-4, 0.0]])
    assert curve_math.arc_frame_into(a, a + tiny[0], a + tiny[1], frame) == 2  # under 1 mm


@EXAMPLES
@given(
    keys=arrays(np.float64, (3, 4), elements=st.floats(-1.0, 1.0, allow_nan=False)),
    s=arrays(np.float64, (9,), elements=st.floats(0.0, 1.0, allow_nan=False)),
    smooth=st.booleans(),
)
def test_the_profile_is_the_slerp_of_its_keys(keys, s, smooth):
    norms = np.linalg.norm(keys, axis=1)
    if norms.min() < 0.1:
        return
    keys = keys / norms[:, None]
    knots = np.array([0.0, 0.4, 1.0])
    steps, quats, rates = np.empty((2, 3)), np.empty((9, 4)), np.empty((9, 3))
    curve_math.profile_steps_into(keys, steps)
    curve_math.profile_into(keys, knots, steps, smooth, s, quats, rates)
    for n, value in enumerate(s):
        i = min(int(np.searchsorted(knots, value, side="right")) - 1, 1)
        step = 2.0 * quat_log(quat_multiply(keys[i] * [1, -1, -1, -1], keys[i + 1]))
        np.testing.assert_allclose(steps[i], step, atol=1e-12)
        u = (value - knots[i]) / (knots[i + 1] - knots[i])
        h = u * u * (3 - 2 * u) if smooth else u
        expected = quat_multiply(keys[i], quat_exp(h * step[None])[0])
        assert quats[n, 0] >= 0.0
        assert abs(quats[n] @ expected) == pytest.approx(1.0, abs=1e-12)  # the same rotation, its sign chosen w >= 0
