"""bfr_gym/envs/random_line.py: every seed gives the task the reference code gave (tests/task_record.py), and
the quick pre-check of a draw rejects only what the exact tests reject."""

import gymnasium as gym
import numpy as np
import pytest

from bfr_gym.core.rotations import axis_angle_matrix, rotation_about
from bfr_gym.envs.random_line import _SIGNS, _clearly_infeasible, _tool_to_world
from tests.task_record import PATH, record


def test_seeds_give_the_recorded_tasks():
    """Seeded resets and the unseeded ones after them: line, orientation, speed, free axes, caps and start
    configuration as recorded before the sampler was made faster (to 1e-12; found bit for bit)."""
    replayed = record()
    with np.load(PATH) as recorded:
        for key in ("seeded", "following"):
            assert replayed[key].shape == recorded[key].shape
            np.testing.assert_allclose(replayed[key], recorded[key], atol=1e-12, rtol=0, err_msg=key)


@pytest.mark.parametrize(
    ("robot", "tool_length"), [("lwr4plus", 0.0), ("lwr4plus", 0.126), ("iiwa14", 0.12), ("panda", 0.12)]
)
def test_quick_check_rejects_only_lines_the_exact_tests_reject(robot, tool_length):
    env = gym.make("bfr_gym/RandomLine-v1", robot=robot, tool_length=tool_length).unwrapped
    rng = np.random.default_rng(0)
    reach = env.reach  # type: ignore[attr-defined]
    quick = 0
    for _ in range(4000):
        u, sign = rng.random(9), _SIGNS[int(rng.integers(2))]
        if _clearly_infeasible(u, sign, reach.wrist_in_tcp, reach.shoulder, reach.wrist_range):
            quick += 1
            assert env._line(u, sign) is None, (u, sign)  # type: ignore[attr-defined]
    assert quick > 1000  # it does reject (about two draws in five)


def test_the_quick_checks_tool_rotation_is_the_exact_ones():
    rng = np.random.default_rng(1)
    for direction, tilt, spin in rng.uniform(-np.pi, np.pi, size=(200, 3)):
        w = rng.uniform(-0.3, 0.3, size=3)
        axis = np.array([np.cos(direction), np.sin(direction), 0.0])
        exact = axis_angle_matrix(axis, tilt) @ rotation_about("y", np.pi) @ rotation_about("z", spin) @ w
        np.testing.assert_allclose(_tool_to_world(direction, tilt, spin, w.tolist()), exact, atol=1e-15)
