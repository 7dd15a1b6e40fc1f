"""The one place that splits episode seeds into training, validation and held-out test ranges.

A RandomLine task is a function of the seed passed to ``reset`` (and of the env's RNG stream after it), so
keeping the ranges disjoint keeps the held-out tasks out of training and out of model selection:

* training (``scripts/train.py --seed``): the vectorised envs are seeded with ``seed + i`` for env ``i``,
  all below :data:`TRAIN_SEED_END`;
* validation (the periodic evaluation during training): :data:`VALIDATION_SEED_START` onwards;
* held-out test (``scripts/evaluate.py``): :data:`TEST_SEED_START` onwards.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

import numpy as np

from bfr_gym.errors import ConfigurationError

#: The task these ranges split, and the default of the agents and scripts (one place for its version).
DEFAULT_ENV_ID: Final = "bfr_gym/RandomLine-v3"
#: Training seeds are ``0 <= seed < TRAIN_SEED_END``.
TRAIN_SEED_END: Final = 1_000_000
#: First seed of the periodic evaluation during training (model selection, progress lines).
VALIDATION_SEED_START: Final = 5_000_000
#: First seed of the held-out evaluation tasks of ``scripts/evaluate.py``.
TEST_SEED_START: Final = 10_000_000


def check_training_seed(seed: int, n_envs: int) -> None:
    """Raise :class:`ConfigurationError` unless ``seed .. seed + n_envs - 1`` lie in the training range."""
    if seed < 0 or seed + n_envs > TRAIN_SEED_END:
        raise ConfigurationError(
            f"training seeds must satisfy 0 <= seed and seed + n_envs <= {TRAIN_SEED_END} (held-out tasks use "
            f"seeds from {TEST_SEED_START}); got seed {seed} with {n_envs} envs"
        )


def validation_seeds(count: int) -> list[int]:
    """The ``count`` fixed seeds of the periodic evaluation during training."""
    return [VALIDATION_SEED_START + k for k in range(count)]


def held_out_seeds(count: int, offset: int = 0) -> list[int]:
    """``count`` held-out seeds, starting ``offset`` into the test range."""
    if count < 0 or offset < 0:
        raise ConfigurationError(f"count and offset must be >= 0, got {count} and {offset}")
    return [TEST_SEED_START + offset + k for k in range(count)]


class TaskReplay:
    """The seed of an env's next unseeded training reset: with probability ``fraction`` one of ``hard_seeds``
    (training tasks to practise on, e.g. those a prior fails), else a fresh training seed. The draws come from a
    generator that :meth:`start` seeds at the env's seeded reset, so a run is reproducible; without hard seeds
    or fraction :meth:`next` leaves every reset to the env's own RNG stream (None)."""

    def __init__(self, hard_seeds: Sequence[int] | None = None, fraction: float = 0.0) -> None:
        self.hard_seeds, self.fraction = list(hard_seeds or []), fraction
        self._draws: np.random.Generator | None = None

    def start(self, seed: int) -> None:
        """Seed the draws from the env's seeded reset with ``seed``."""
        self._draws = np.random.default_rng([seed, 12])

    def next(self) -> int | None:
        """The seed for the next unseeded reset (None: the env's own stream)."""
        if self._draws is None or not (self.hard_seeds or self.fraction):
            return None
        if self.hard_seeds and self._draws.random() < self.fraction:
            return int(self.hard_seeds[int(self._draws.integers(len(self.hard_seeds)))])
        return int(self._draws.integers(TRAIN_SEED_END))
