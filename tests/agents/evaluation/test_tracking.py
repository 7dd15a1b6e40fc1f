"""The dynamic plant's measured tracking, and cost against the independent judge."""

import gymnasium as gym
import pytest

import bfr_gym  # noqa: F401
from agents.evaluation.tracking import track_episode


@pytest.mark.parametrize("robot", ["lwr4plus", "iiwa14"])
def test_eq13_keeps_the_measured_tcp_on_the_papers_line(robot):
    """Before the inverse-dynamics feed-forward 104 (LWR4+) and 116 (iiwa 14) of the 200 steps cost."""
    env = gym.make("bfr_gym/LineTracking-v2", plant="dynamic", robot=robot, free_axes="ry")
    episode = track_episode(env, "bfr_gym/LineTracking-v2", 0, "eq13")
    assert episode.success and episode.steps == 200
    assert episode.cost_steps == 0 and episode.judged_steps == 0
    assert episode.worst_position_error < 1e-3 and episode.worst_rotation_error < 1e-3


def test_cost_counts_every_excursion_the_judge_sees_under_bang_bang():
    env = gym.make("bfr_gym/RandomLine-v3", plant="dynamic")
    episodes = [track_episode(env, "bfr_gym/RandomLine-v3", seed, "bang_bang") for seed in range(3)]
    assert sum(e.judged_steps for e in episodes) > 0  # the attack does take the measured TCP out
    assert sum(e.missed_by_cost for e in episodes) == 0
