"""The lookahead policy's settings and what it anticipates: its configuration, presets, the predictions it acts on."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agents.policies.lookahead_kernel import MAX_TERMS
from bfr_gym.errors import ConfigurationError
from bfr_gym.paths import Timing

FloatArray = NDArray[np.float64]
Observation = NDArray[np.float32]


@dataclass(frozen=True)
class LookaheadConfig:
    """Constants of :class:`~agents.policies.lookahead.LookaheadPolicy`.

    Attributes:
        horizons: How far ahead the predictions are [s]; ``inf`` is the path's end.
        gain: ``K_a``: self-motion speed per unit margin gradient [rad/s per (1/rad)].
        temperature: Softness of the minimum over predicted margins (margins are 1 at mid-range, 0 at a limit).
        probe: Step along the null vector for the central difference [rad].
        iterations: Newton steps per predicted pose.
        critical_fraction: Eq. 13's ``a``.
        eq13_gain: Eq. 13's ``K_n`` [1/s].
        free_axes: Also steer the free deviations (module docstring); False is the 1-D rule above.
        bound_fraction: With ``free_axes``: the held deviation is clipped into this fraction of each future
            bound, so that the margin gradient stops pulling further towards a bound beyond it.
        keep_fraction: With ``free_axes``: the fraction ``c`` of the bounds ``keep_horizon`` ahead that the
            deviation is pulled back into, ``-keep_gain · (δ - clip(δ, c · lower, c · upper))`` [m/s, rad/s]
            on the free axes (realised in the null space of the constrained rows), before the bounds shrink
            onto it (the env ends an episode at a bound stop).
        keep_horizon: How far ahead the bounds of that pull-back are taken [s].
        keep_gain: Its gain [1/s]; 0 leaves it out.
        steer_positions: With ``free_axes``: steer free position axes too; False steers only the free
            rotation axes (the position rows then count as constrained for the steering).
    """

    horizons: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0, math.inf)
    gain: float = 20.0
    temperature: float = 0.05
    probe: float = 0.02
    iterations: int = 8
    critical_fraction: float = 0.9
    eq13_gain: float = 10.0
    free_axes: bool = False
    bound_fraction: float = 1.0
    keep_fraction: float = 1.0
    keep_horizon: float = 0.0
    keep_gain: float = 0.0
    steer_positions: bool = True

    def __post_init__(self) -> None:
        most = MAX_TERMS // 7
        if not 1 <= len(self.horizons) <= most:
            raise ConfigurationError(f"LookaheadConfig needs 1 to {most} horizons, got {len(self.horizons)}")


#: The free-axes rule with the settings chosen on validation seeds (agents/policies/README.md): steer the free
#: rotation axes, hold half the bounds 1 s ahead.
FREE_AXES = LookaheadConfig(
    free_axes=True, steer_positions=False, keep_gain=5.0, keep_fraction=0.5, keep_horizon=1.0, bound_fraction=0.5
)


@dataclass(frozen=True)
class Anticipation:
    """One :meth:`~agents.policies.lookahead.LookaheadPolicy.analyse`: its action and the predictions behind it.

    Attributes:
        action: The policy's action (7,) in [-1, 1].
        margins: (k, 7) predicted joint margins at the k distinct horizons (the mean of the two probes).
        slope: ``dm/dσ``, the soft-minimum margin's derivative along ``direction`` [1/rad].
        direction: The unit null vector of the Jacobian (7,); with ``free_axes`` on a task with free axes,
            the unit margin gradient in the null space of the constrained rows (the added term is still
            ``K_a · slope · direction``).
    """

    action: Observation
    margins: FloatArray
    slope: float
    direction: FloatArray


def horizon_times(timing: Timing, now: float, horizons: Sequence[float]) -> list[float]:
    """The distinct times ``min(now + horizon, end)`` [s] in order: when the predictions are taken."""
    return sorted({min(now + h, timing.duration) for h in horizons})


@dataclass(frozen=True)
class BatchAnticipation:
    """One :meth:`~agents.policies.lookahead.LookaheadBatch.analyse` of ``n`` envs (:class:`Anticipation`'s fields,
    stacked).

    Attributes:
        action: (n, 7) float32. margins: (n, h, 7) for the ``h`` horizons; env ``i``'s first ``counts[i]`` rows
            are its distinct horizons, the rest repeat its last one. counts: (n,). slope: (n,) [1/rad].
        direction: (n, 7). goal: (n, 3) the path's end position [m].
    """

    action: Observation
    margins: FloatArray
    counts: NDArray[np.int64]
    slope: FloatArray
    direction: FloatArray
    goal: FloatArray
