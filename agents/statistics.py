"""Honest statistics for success rates: confidence intervals, and paired comparisons on the same tasks.

Every policy in an evaluation runs on the same tasks, so two policies are compared task by task: only the
tasks where exactly one of them succeeds (the discordant pairs) carry information about which is better.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

#: Two-sided 95 % normal quantile.
Z_95 = 1.959963984540054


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
    """The Wilson score interval of ``successes`` out of ``trials`` (> 0): unlike the normal approximation it
    stays inside [0, 1] and keeps its coverage near rates of 0 or 1, where these policies live."""
    if trials <= 0 or not 0 <= successes <= trials:
        raise ValueError(f"need 0 <= successes <= trials and trials > 0, got {successes} of {trials}")
    p = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1.0 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return Interval(p, max(0.0, centre - half), min(1.0, centre + half))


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
    n = wins + losses
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(wins, losses) + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


#: Two-sided 95 % quantiles of Student's t for 1 to 30 degrees of freedom.
_T_95: Final = (
    12.7062, 4.3027, 3.1824, 2.7764, 2.5706, 2.4469, 2.3646, 2.3060, 2.2622, 2.2281,
    2.2010, 2.1788, 2.1604, 2.1448, 2.1314, 2.1199, 2.1098, 2.1009, 2.0930, 2.0860,
    2.0796, 2.0739, 2.0687, 2.0639, 2.0595, 2.0555, 2.0518, 2.0484, 2.0452, 2.0423,
)  # fmt: skip


def t_quantile_95(dof: int) -> float:
    """Two-sided 95 % quantile of Student's t with ``dof`` >= 1 degrees of freedom (table to 30, then the
    Cornish-Fisher expansion, within 1e-4 there): no SciPy needed."""
    if dof < 1:
        raise ValueError(f"need at least 1 degree of freedom, got {dof}")
    if dof <= len(_T_95):
        return _T_95[dof - 1]
    z = Z_95
    return z + (z**3 + z) / (4 * dof) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * dof**2)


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
