"""agents/screening.py: the batched screening gives each task's outcome and end reason as a single episode does,
and keeps to training seeds."""

import json

import gymnasium as gym
import pytest

import bfr_gym  # noqa: F401
from agents.evaluation import run_episode
from agents.lookahead import LookaheadPolicy
from agents.screening import load_seed_pool, screen
from bfr_gym.errors import ConfigurationError

ENV = "bfr_gym/RandomLine-v2"


def test_the_batched_screening_matches_single_episodes():
    """Three sub-envs for five tasks (the last batch is padded), failures among them."""
    task_seeds = [2, 3, 5, 6, 7]
    env = gym.make(ENV)
    policy = LookaheadPolicy(env)
    expected = {}
    for seed in task_seeds:
        episode = run_episode(env, policy, seed)
        if not episode.success:
            expected[seed] = episode.end_reason
    assert expected and len(expected) < len(task_seeds)
    assert screen(ENV, task_seeds, num_envs=3) == expected


def test_screening_keeps_to_training_seeds(tmp_path):
    with pytest.raises(ConfigurationError, match="training seeds"):
        screen(ENV, [5_000_000])
    assert screen(ENV, [3]) == {}  # the lookahead solves task 3
    path = tmp_path / "pool.json"
    path.write_text(json.dumps({"failures": [3, 10_000_001]}))
    with pytest.raises(ConfigurationError, match="training seeds"):
        load_seed_pool(path)
    path.write_text(json.dumps({"failures": [3, 4]}))
    assert load_seed_pool(path) == [3, 4]
