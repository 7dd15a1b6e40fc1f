"""agents/common/seeds.py: the seed ranges stay apart, and a task replay draws reproducibly from its pool or the
training range."""

import pytest

from agents.common.seeds import TEST_SEED_START, TRAIN_SEED_END, TaskReplay, check_training_seed, held_out_seeds
from bfr_gym.errors import ConfigurationError


def test_training_seeds_must_stay_below_the_training_end():
    check_training_seed(TRAIN_SEED_END - 2, 2)
    with pytest.raises(ConfigurationError, match="training seeds"):
        check_training_seed(TRAIN_SEED_END - 1, 2)
    assert held_out_seeds(2, offset=3) == [TEST_SEED_START + 3, TEST_SEED_START + 4]


def test_a_replay_leaves_resets_alone_until_seeded_or_without_a_pool():
    assert TaskReplay([3, 4], 1.0).next() is None  # not started: the env's own stream
    plain = TaskReplay()
    plain.start(0)
    assert plain.next() is None


def test_a_replay_draws_its_pool_or_fresh_training_seeds_reproducibly():
    draws = []
    for _ in range(2):
        replay = TaskReplay([3, 4], 0.5)
        replay.start(7)
        draws.append([replay.next() for _ in range(200)])
    assert draws[0] == draws[1]
    pooled = [seed for seed in draws[0] if seed in (3, 4)]
    assert 60 < len(pooled) < 140 and {3, 4} <= set(pooled)
    assert all(seed is not None and 0 <= seed < TRAIN_SEED_END for seed in draws[0])
    always = TaskReplay([3, 4], 1.0)
    always.start(7)
    assert {always.next() for _ in range(50)} == {3, 4}
