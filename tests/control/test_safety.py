"""The extensions that make the bound strict: inward rates, shrunk saturation, collapsed zones, step-ahead clamp.

The compiled functions act on one direction; :class:`safety` applies them to whole arrays.
"""

from types import SimpleNamespace

import numpy as np
import pytest

from bfr_gym.control import equations
from bfr_gym.control import safety as compiled

eq = SimpleNamespace(dead_zone_edges=np.vectorize(equations.dead_zone_edges))
safety = SimpleNamespace(
    **{
        name: np.vectorize(getattr(compiled, name))
        for name in ("inward_rates", "self_motion_limit", "collapse_inverted", "step_ahead_limits")
    }
)


def test_inward_rates_are_zero_for_static_and_widening_bounds():
    lower, upper = np.array([-0.2, -0.1]), np.array([0.3, 0.1])
    zero = np.zeros(2)
    for nxt_lo, nxt_hi in ((lower, upper), (lower - 0.01, upper + 0.01)):
        rate_lo, rate_hi = safety.inward_rates(lower, upper, nxt_lo, nxt_hi, 0.001)
        np.testing.assert_array_equal(rate_lo, zero)
        np.testing.assert_array_equal(rate_hi, zero)


def test_inward_rates_measure_shrinking_bounds_per_second():
    lower, upper = np.array([-0.2, -0.1]), np.array([0.3, 0.1])
    rate_lo, rate_hi = safety.inward_rates(
        lower, upper, lower + np.array([0.001, 0.0]), upper - np.array([0.0, 0.002]), 0.01
    )
    np.testing.assert_allclose(rate_lo, [0.1, 0.0])
    np.testing.assert_allclose(rate_hi, [0.0, 0.2])
    assert np.all(rate_lo >= 0) and np.all(rate_hi >= 0)


def test_self_motion_limit_is_the_configured_limit_for_wide_static_bounds():
    """With static bounds the saturation is the user's ``xbar``: eq. (12) unchanged."""
    limit = np.array([1.0, 0.5])
    xbar = safety.self_motion_limit(
        np.array([-0.2, -0.1]), np.array([0.3, 0.1]), limit, np.full(2, 100.0), np.zeros(2), np.zeros(2)
    )
    np.testing.assert_array_equal(xbar, limit)


def test_self_motion_limit_shrinks_to_leave_a_non_empty_dead_zone():
    lower, upper, kp = np.array([-0.004]), np.array([0.002]), np.array([100.0])
    rate_lo, rate_hi = np.array([0.1]), np.array([0.05])
    xbar = safety.self_motion_limit(lower, upper, np.array([1.0]), kp, rate_lo, rate_hi)
    np.testing.assert_allclose(xbar, 0.5 * (100 * 0.006 - 0.15))
    low_edge, high_edge = eq.dead_zone_edges(lower + rate_lo / kp, upper - rate_hi / kp, -xbar, xbar, kp)
    np.testing.assert_allclose(low_edge, high_edge, atol=1e-15)  # exactly empty, not inverted


def test_self_motion_limit_is_zero_when_the_bounds_close_faster_than_kp_can_follow():
    xbar = safety.self_motion_limit(
        np.array([-0.001, 0.0]), np.array([0.001, 0.0]), np.ones(2), np.full(2, 100.0), np.ones(2), np.ones(2)
    )
    np.testing.assert_array_equal(xbar, [0.0, 0.0])


def test_collapse_inverted_keeps_ordered_zones_and_shrinks_inverted_ones_to_their_middle():
    lower, upper = np.array([-0.1, 0.2, 0.0]), np.array([0.1, -0.1, 0.0])
    new_lower, new_upper = safety.collapse_inverted(lower, upper)
    np.testing.assert_array_equal(new_lower, [-0.1, 0.05, 0.0])
    np.testing.assert_array_equal(new_upper, [0.1, 0.05, 0.0])
    assert np.all(new_lower <= new_upper)


@pytest.mark.parametrize("dt", [0.001, 0.004])
def test_step_ahead_limits_put_the_linearised_next_error_exactly_on_the_next_bounds(dt):
    rng = np.random.default_rng(int(dt * 1e4))
    error = rng.uniform(-0.1, 0.1, 4)
    v_d = rng.normal(size=4)
    next_lo, next_hi = error - rng.uniform(0, 0.01, 4), error + rng.uniform(0, 0.01, 4)
    lowest, highest = safety.step_ahead_limits(error, v_d, next_lo, next_hi, dt)
    assert np.all(lowest <= highest)
    np.testing.assert_allclose(error + dt * (v_d - lowest), next_hi, atol=1e-12)
    np.testing.assert_allclose(error + dt * (v_d - highest), next_lo, atol=1e-12)
    for xdot in np.linspace(lowest, highest, 7):
        following = error + dt * (v_d - xdot)
        assert np.all(following >= next_lo - 1e-12) and np.all(following <= next_hi + 1e-12)
