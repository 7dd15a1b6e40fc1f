"""The one place that splits episode seeds into training, validation and held-out test ranges.

A RandomLine task is a function of the seed passed to ``reset`` (and of the env's RNG stream after it), so
keeping the ranges disjoint keeps the held-out tasks out of training and out of model selection:

* training (``scripts/train.py --seed``): the vectorised envs are seeded with ``seed + i`` for env ``i``,
  all below :data:`TRAIN_SEED_END`;
* validation (the periodic evaluation during training): :data:`VALIDATION_SEED_START` onwards;
* held-out test (``scripts/evaluate.py``): :data:`TEST_SEED_START` onwards.
"""

from __future__ import annotations

from typing import Final

from bfr_gym.errors import ConfigurationError

#: The task these ranges split, and the default of the agents and scripts (one place for its version).
DEFAULT_ENV_ID: Final = "bfr_gym/RandomLine-v2"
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
