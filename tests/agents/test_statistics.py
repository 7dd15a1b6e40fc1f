"""Confidence intervals and paired comparisons of success rates."""

import math

import numpy as np
import pytest

from agents.statistics import mean_interval, paired_comparison, sign_test, t_quantile_95, wilson_interval


def test_wilson_interval_matches_a_textbook_value_and_stays_in_range():
    interval = wilson_interval(81, 100)  # p = 0.81, n = 100: [0.7222, 0.8749]
    assert interval.rate == 0.81
    assert interval.low == pytest.approx(0.7222, abs=1e-4) and interval.high == pytest.approx(0.8749, abs=1e-4)
    perfect = wilson_interval(500, 500)
    assert perfect.high == 1.0 and 0.99 < perfect.low < 1.0
    assert wilson_interval(0, 10).low == 0.0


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
    assert sign_test(10, 0) == pytest.approx(2 / 2**10)
    assert sign_test(7, 2) == pytest.approx(2 * sum(math.comb(9, k) for k in range(3)) / 2**9)


def test_t_quantile_matches_scipy():
    stats = pytest.importorskip("scipy.stats")
    for dof in (*range(1, 40), 60, 120, 1000):
        assert t_quantile_95(dof) == pytest.approx(stats.t.ppf(0.975, dof), abs=1e-4), dof
    with pytest.raises(ValueError, match="degree of freedom"):
        t_quantile_95(0)


def test_mean_interval_over_seeds():
    interval = mean_interval([0.8, 0.9, 1.0])  # mean 0.9, sd 0.1, t(2) = 4.303: half-width 0.2484
    assert interval is not None and interval.rate == pytest.approx(0.9)
    assert interval.low == pytest.approx(0.9 - 0.24843, abs=1e-4) and interval.high == pytest.approx(1.14843, abs=1e-4)
    clipped = mean_interval([0.8, 0.9, 1.0], 0.0, 1.0)
    assert clipped is not None and clipped.high == 1.0 and clipped.low == interval.low
    assert mean_interval([0.5]) is None and mean_interval([]) is None
    same = mean_interval([0.7, 0.7])
    assert same is not None and same.low == same.high == pytest.approx(0.7)
