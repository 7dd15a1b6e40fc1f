"""RandomPath-v2: the kinds of path it draws, their timing and frames, and determinism."""

import gymnasium as gym
import numpy as np
import pytest

from bfr_gym.core.rotations import matrix_from_quat
from bfr_gym.curves import ArcPath, SplinePath
from bfr_gym.envs.observation import joint_margins
from bfr_gym.envs.random_path import MAX_LENGTH, ToolFrame
from bfr_gym.paths import SmoothTiming

ENV_ID = "bfr_gym/RandomPath-v2"


@pytest.fixture(scope="module")
def tasks():
    env = gym.make(ENV_ID).unwrapped
    drawn = []
    for seed in range(12):
        env.reset(seed=seed)
        drawn.append(env.task)
    return env, drawn


def test_lines_arcs_and_splines_are_drawn(tasks):
    _, drawn = tasks
    kinds = {type(t.timing.path) for t in drawn}
    assert kinds == {ArcPath, SplinePath}
    straight = [t for t in drawn if isinstance(t.timing.path, SplinePath) and len(t.timing.path.points) == 2]
    curved = [t for t in drawn if isinstance(t.timing.path, SplinePath) and len(t.timing.path.points) == 4]
    assert straight and curved


def test_paths_start_at_the_start_configuration_and_end_at_rest(tasks):
    env, drawn = tasks
    for task in drawn:
        timing = task.timing
        assert isinstance(timing, SmoothTiming) and 0.3 <= timing.path.length <= MAX_LENGTH
        position, rotation = env.kinematics.pose_at(task.q0)
        np.testing.assert_allclose(position, timing.path.position(0.0), atol=1e-8)
        np.testing.assert_allclose(rotation, matrix_from_quat(timing.path.quaternion(0.0)), atol=1e-8)
        assert np.allclose(timing.target(0.0)[3], 0.0) and np.allclose(timing.target(timing.duration)[3], 0.0)


def test_start_configurations_keep_their_margins_and_touch_nothing(tasks):
    env, drawn = tasks
    for task in drawn:
        assert joint_margins(task.q0, env.lower_limits, env.upper_limits).min() >= 0.05
        assert env._collision_free(task.q0)
        position, rotation = env.kinematics.pose_at(task.q0)
        assert 0.3 <= np.linalg.norm(position[:2]) <= 0.7 and 0.2 <= position[2] <= 0.7
        assert -rotation[2, 2] >= np.cos(np.radians(45.0)) - 1e-12


def test_the_task_frame_turns_with_the_tool(tasks):
    _, drawn = tasks
    task = next(t for t in drawn if t.region.k)
    frame = task.region._frame.frame
    assert isinstance(frame, ToolFrame)
    s = np.linspace(0.0, 1.0, 5)
    np.testing.assert_allclose(task.region.sample_frames(s), np.array([task.region.frame(x) for x in s]), atol=1e-15)
    np.testing.assert_allclose(task.region.frame(1.0), matrix_from_quat(task.timing.path.quaternion(1.0)), atol=1e-12)


def test_the_same_seed_draws_the_same_task():
    first, second = gym.make(ENV_ID).unwrapped, gym.make(ENV_ID).unwrapped
    first.reset(seed=41)
    second.reset(seed=41)
    np.testing.assert_array_equal(first.task.q0, second.task.q0)
    s = np.linspace(0.0, 1.0, 9)
    np.testing.assert_array_equal(first.task.timing.path.sample(s)[0], second.task.timing.path.sample(s)[0])
