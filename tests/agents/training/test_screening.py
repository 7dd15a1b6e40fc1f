"""agents/training/screening.py: the batched screening gives each task's outcome and end reason as a single episode
does, and keeps to training seeds."""

import json
from pathlib import Path

import gymnasium as gym
import pytest

import bfr_gym  # noqa: F401
from agents.evaluation.rollouts import run_episode
from agents.policies.lookahead import LookaheadPolicy
from agents.training.screening import load_seed_pool, screen
from bfr_gym.errors import ConfigurationError

ENV = "bfr_gym/RandomLine-v3"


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
    path.write_text(json.dumps({"env_id": ENV, "failures": [3, 10_000_001]}))
    with pytest.raises(ConfigurationError, match="training seeds"):
        load_seed_pool(path, ENV, {})
    path.write_text(json.dumps({"env_id": ENV, "failures": [3, 4]}))
    assert load_seed_pool(path, ENV, {}) == [3, 4]


def test_a_pool_is_refused_for_another_env_or_other_kwargs(tmp_path):
    """Seeds name tasks of one env made one way: elsewhere they would replay unrelated tasks."""
    path = tmp_path / "pool.json"
    path.write_text(json.dumps({"env_id": ENV, "env_kwargs": {"robot": "iiwa14"}, "failures": [3]}))
    assert load_seed_pool(path, ENV, {"robot": "iiwa14"}) == [3]
    for env_id, kwargs in ((ENV, {}), ("bfr_gym/LineTracking-v2", {"robot": "iiwa14"})):
        with pytest.raises(ConfigurationError, match="screen this env's training tasks"):
            load_seed_pool(path, env_id, kwargs)
    path.write_text(json.dumps({"failures": [3]}))  # not written by agents.training.screening
    with pytest.raises(ConfigurationError, match="no 'env_id'"):
        load_seed_pool(path, ENV, {})


def test_the_shipped_pool_is_the_screening_of_its_seed_range():
    """agents/policies/lookahead_failures.json (train.py's default --hard-seeds): a stretch of its range screened
    again gives the same failures and end reasons."""
    shipped = json.loads((Path(__file__).resolve().parents[3] / "agents/policies/lookahead_failures.json").read_text())
    assert (shipped["env_id"], shipped["env_kwargs"], shipped["screened"]) == (ENV, {}, [0, 18_000])
    stretch = range(17_800, 18_000)
    expected = {s: shipped["end_reasons"][str(s)] for s in shipped["failures"] if s in stretch}
    assert expected and screen(ENV, list(stretch)) == expected
