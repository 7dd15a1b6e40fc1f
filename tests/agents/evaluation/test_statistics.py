"""Confidence intervals and paired comparisons of success rates."""

import math

import numpy as np
import pytest
from scipy import stats  # type: ignore[import-untyped]

from agents.evaluation.statistics import (
    Z_95,
    mean_interval,
    paired_comparison,
    sign_test,
    t_quantile_95,
    wilson_interval,
)


def wilson_by_hand(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson (1927) score interval, the closed form, as a reference for scipy's."""
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    return max(0.0, centre - half), min(1.0, centre + half)


def test_wilson_interval_matches_a_textbook_value_and_stays_in_range():
    interval = wilson_interval(81, 100)  # p = 0.81, n = 100: [0.7222, 0.8749]
    assert interval.rate == 0.81
    assert interval.low == pytest.approx(0.7222, abs=1e-4) and interval.high == pytest.approx(0.8749, abs=1e-4)
    perfect = wilson_interval(500, 500)
    assert perfect.high == 1.0 and 0.99 < perfect.low < 1.0
    assert wilson_interval(0, 10).low == 0.0


def test_wilson_interval_is_the_closed_form():
    low, high = wilson_interval(486, 500).low, wilson_interval(486, 500).high
    assert low == pytest.approx(0.953554, abs=1e-6) and high == pytest.approx(0.983249, abs=1e-6)
    for trials in (1, 2, 3, 10, 37, 100, 500, 1300):
        for successes in range(trials + 1):
            interval = wilson_interval(successes, trials)
            assert (interval.low, interval.high) == pytest.approx(wilson_by_hand(successes, trials), abs=1e-12)
    for z in (1.0, 2.5758293035489004):  # another level: 68 %, 99 %
        interval = wilson_interval(7, 40, z)
        assert (interval.low, interval.high) == pytest.approx(wilson_by_hand(7, 40, z), abs=1e-12)
    assert float(stats.norm.ppf(0.975)) == pytest.approx(Z_95, abs=1e-15)


def test_wilson_interval_covers_the_true_rate_about_95_percent_of_the_time():
    rng = np.random.default_rng(0)
    trials, rate = 500, 0.92
    covered = 0
    for _ in range(2000):
        interval = wilson_interval(int(rng.binomial(trials, rate)), trials)
        covered += interval.low <= rate <= interval.high
    assert 0.93 <= covered / 2000 <= 0.97


def test_wilson_interval_refuses_impossible_counts():
    with pytest.raises(ValueError, match="successes <= trials"):
        wilson_interval(5, 4)


def test_paired_comparison_counts_discordant_tasks_only():
    a = [True, True, False, False, True]
    b = [True, False, True, False, False]
    result = paired_comparison(a, b)
    assert (result.wins, result.losses, result.ties) == (2, 1, 2)
    with pytest.raises(ValueError, match="same tasks"):
        paired_comparison(a, b[:3])


def test_sign_test_is_exact():
    assert sign_test(0, 0) == 1.0
    assert sign_test(12, 12) == 1.0
    assert sign_test(3, 0) == sign_test(0, 3) == 0.25
    assert sign_test(10, 0) == pytest.approx(2 / 2**10, rel=1e-12)
    for wins, losses in ((7, 2), (2, 7), (21, 5), (60, 45), (300, 340)):
        tail = sum(math.comb(wins + losses, k) for k in range(min(wins, losses) + 1))
        exact = min(1.0, 2 * tail / 2 ** (wins + losses))
        assert sign_test(wins, losses) == pytest.approx(exact, rel=1e-12), (wins, losses)
    assert 0.25 < sign_test(1000, 950) < 0.29  # beyond 2**1023, where float tails overflow; normal approx. 0.26
    with pytest.raises(ValueError, match="counts >= 0"):
        sign_test(-1, 3)


def test_t_quantile_is_exact():
    assert t_quantile_95(1) == pytest.approx(12.7062047361747, abs=1e-9)  # published tables' values
    assert t_quantile_95(2) == pytest.approx(4.30265272974946, abs=1e-9)
    assert t_quantile_95(30) == pytest.approx(2.04227245630124, abs=1e-9)
    assert t_quantile_95(10**6) == pytest.approx(Z_95, abs=1e-5)
    with pytest.raises(ValueError, match="degree of freedom"):
        t_quantile_95(0)


def test_mean_interval_over_seeds():
    interval = mean_interval([0.8, 0.9, 1.0])  # mean 0.9, sd 0.1, t(2) = 4.3027: half-width 0.24841
    half = 4.30265272974946 * 0.1 / math.sqrt(3)
    assert interval is not None and interval.rate == pytest.approx(0.9)
    assert (interval.low, interval.high) == pytest.approx((0.9 - half, 0.9 + half), abs=1e-12)
    clipped = mean_interval([0.8, 0.9, 1.0], 0.0, 1.0)
    assert clipped is not None and clipped.high == 1.0 and clipped.low == interval.low
    assert mean_interval([0.5]) is None and mean_interval([]) is None
    same = mean_interval([0.7, 0.7])
    assert same is not None and same.low == same.high == pytest.approx(0.7)
