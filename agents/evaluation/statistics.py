"""Honest statistics for success rates: confidence intervals, and paired comparisons on the same tasks.

Every policy in an evaluation runs on the same tasks, so two policies are compared task by task: only the
tasks where exactly one of them succeeds (the discordant pairs) carry information about which is better.
The maths is :mod:`scipy.stats`'s (a core dependency), imported where it is used: it takes about a second
to import, and every evaluation worker and script imports this module.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

#: Two-sided 95 % normal quantile, ``scipy.stats.norm.ppf(0.975)``.
Z_95: Final = 1.959963984540054


@dataclass(frozen=True)
class Interval:
    """A rate or mean with its 95 % confidence interval (Wilson score for a success rate, all in [0, 1];
    Student-t over seeds for a mean: :func:`mean_interval`)."""

    rate: float
    low: float
    high: float

    def __str__(self) -> str:
        return f"{self.rate:.3f} [{self.low:.3f}, {self.high:.3f}]"


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> Interval:
    """The Wilson score interval of ``successes`` out of ``trials`` (> 0) at the two-sided normal quantile
    ``z``: unlike the normal approximation it stays inside [0, 1] and keeps its coverage near rates of 0 or 1,
    where these policies live."""
    if trials <= 0 or not 0 <= successes <= trials:
        raise ValueError(f"need 0 <= successes <= trials and trials > 0, got {successes} of {trials}")
    from scipy import special, stats  # type: ignore[import-untyped]

    confidence = 1.0 - 2.0 * float(special.ndtr(-z))
    # The interval does not depend on the test's null rate; the observed one spares computing a p-value.
    test = stats.binomtest(successes, trials, successes / trials)
    ci = test.proportion_ci(confidence_level=confidence, method="wilson")
    return Interval(successes / trials, max(0.0, float(ci.low)), min(1.0, float(ci.high)))


@dataclass(frozen=True)
class PairedComparison:
    """Outcomes of policy A against policy B on the same tasks.

    Attributes:
        wins: Tasks A solves and B does not.
        losses: Tasks B solves and A does not.
        ties: Tasks both or neither solve.
        p_value: Exact two-sided McNemar (sign) test of ``wins`` against ``losses``: the probability of a split
            at least this uneven if both policies were equally good.
    """

    wins: int
    losses: int
    ties: int
    p_value: float


def paired_comparison(a: Sequence[bool], b: Sequence[bool]) -> PairedComparison:
    """Compare per-task successes ``a`` and ``b`` (same tasks, same order)."""
    if len(a) != len(b):
        raise ValueError(f"paired outcomes need the same tasks: {len(a)} against {len(b)}")
    wins = sum(1 for x, y in zip(a, b, strict=True) if x and not y)
    losses = sum(1 for x, y in zip(a, b, strict=True) if y and not x)
    return PairedComparison(wins, losses, len(a) - wins - losses, sign_test(wins, losses))


def sign_test(wins: int, losses: int) -> float:
    """Exact two-sided binomial test of ``wins`` against ``losses`` at p = 1/2 (1 when there are none)."""
    if wins < 0 or losses < 0:
        raise ValueError(f"need counts >= 0, got {wins} wins and {losses} losses")
    if wins + losses == 0:
        return 1.0
    from scipy import stats  # type: ignore[import-untyped]

    return min(1.0, float(stats.binomtest(wins, wins + losses, 0.5).pvalue))


def t_quantile_95(dof: int) -> float:
    """Two-sided 95 % quantile of Student's t with ``dof`` >= 1 degrees of freedom."""
    if dof < 1:
        raise ValueError(f"need at least 1 degree of freedom, got {dof}")
    from scipy import stats  # type: ignore[import-untyped]

    return float(stats.t.ppf(0.975, dof))


def mean_interval(values: Sequence[float], low: float = -math.inf, high: float = math.inf) -> Interval | None:
    """The mean of ``values`` (one per independent run, e.g. per training seed) with its 95 % Student-t
    interval, clipped to ``[low, high]`` (the range the quantity can take); ``None`` for fewer than 2 values,
    whose spread says nothing."""
    if len(values) < 2:
        return None
    mean = math.fsum(values) / len(values)
    spread = math.sqrt(math.fsum((v - mean) ** 2 for v in values) / (len(values) - 1))
    half = t_quantile_95(len(values) - 1) * spread / math.sqrt(len(values))
    return Interval(mean, max(low, mean - half), min(high, mean + half))
