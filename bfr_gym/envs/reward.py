"""The reward's weights: one place for what an agent step is worth."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from bfr_gym.errors import ConfigurationError
from bfr_gym.validation import real_number


@dataclass(frozen=True)
class RewardWeights:
    """Reward per agent step ``r = dt_a (margin * joint_margin - deviation * bound_usage
    - action * mean(a^2))``, plus ``success`` at a successful end or ``failure`` (negative) at a joint
    limit, a collision, or a missed goal. ``dt_a`` is the agent period [s]."""

    success: float = 10.0
    failure: float = -10.0
    margin: float = 1.0
    deviation: float = 0.1
    action: float = 0.05

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:  # floats, so that every reward term has one type
            value = real_number(f"reward_weights.{name}", getattr(self, name), low=-math.inf, low_inclusive=True)
            object.__setattr__(self, name, value)

    @classmethod
    def of(cls, value: RewardWeights | Mapping[str, float] | None) -> RewardWeights:
        """``value`` as weights: None gives the defaults; a mapping may set any of the fields by name."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        fields = tuple(cls.__dataclass_fields__)
        if not isinstance(value, Mapping) or not set(value) <= set(fields):
            raise ConfigurationError(
                f"reward_weights must be RewardWeights or a mapping of {fields} to numbers, got {value!r}"
            )
        return cls(**value)
