"""bfr_gym/envs/random_line.py and line_draws.py: every seed gives the recorded task (tests/task_record.py), and
every drawn task has the properties the env's docstring promises, on every shipped robot."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from bfr_gym.core.rotations import quat_from_matrix
from bfr_gym.envs import random_line
from bfr_gym.envs.line_draws import first_goal, first_start
from bfr_gym.envs.observation import joint_margins
from bfr_gym.robot.chain import forward_kinematics
from bfr_gym.robot.ik import CompiledIK
from tests.task_record import PATH, record


def test_seeds_give_the_recorded_tasks():
    """Seeded resets and the unseeded ones after them: line, orientation, speed, free axes, caps and start
    configuration as recorded (to 1e-12)."""
    replayed = record()
    with np.load(PATH) as recorded:
        for key in ("seeded", "following"):
            assert replayed[key].shape == recorded[key].shape
            np.testing.assert_allclose(replayed[key], recorded[key], atol=1e-12, rtol=0, err_msg=key)


def _azimuth_between(a: np.ndarray, b: np.ndarray) -> float:
    turn = np.arctan2(b[1], b[0]) - np.arctan2(a[1], a[0])
    return float(abs((turn + np.pi) % (2.0 * np.pi) - np.pi))


@pytest.mark.parametrize(("robot", "tool_length"), [("lwr4plus", None), ("iiwa14", 0.12), ("panda", 0.12)])
def test_every_drawn_task_keeps_the_documented_ranges(robot, tool_length):
    env = gym.make("bfr_gym/RandomLine-v3", robot=robot, tool_length=tool_length).unwrapped
    chain, probe = env._chain, mujoco.MjData(env.model)  # type: ignore[attr-defined]
    ik = CompiledIK(env.kinematics)  # type: ignore[attr-defined]
    lower, upper = env.lower_limits, env.upper_limits  # type: ignore[attr-defined]
    for seed in range(40):
        env.reset(seed=seed)
        task = env.task  # type: ignore[attr-defined]
        path, q0 = task.timing.path, task.q0
        assert joint_margins(q0, lower, upper).min() >= random_line.MIN_START_MARGIN - 1e-12
        start, rotation, _, _ = forward_kinematics(q0, chain)
        np.testing.assert_allclose(path.start, start, atol=1e-12)  # the path starts at the start's TCP pose
        np.testing.assert_allclose(task.region.constant_frame, rotation, atol=1e-12)
        assert -rotation[2, 2] >= np.cos(random_line.MAX_TILT) - 1e-12  # tool axis within 45 deg of down
        for point in (path.start, path.end):
            assert random_line.RADIUS_RANGE[0] - 1e-12 <= np.hypot(*point[:2]) <= random_line.RADIUS_RANGE[1] + 1e-12
            assert random_line.HEIGHT_RANGE[0] - 1e-12 <= point[2] <= random_line.HEIGHT_RANGE[1] + 1e-12
        sweep = _azimuth_between(path.start, path.end)
        assert random_line.SWEEP_RANGE[0] - 1e-9 <= sweep <= random_line.SWEEP_RANGE[1] + 1e-9
        assert np.linalg.norm(path.end - path.start) >= random_line.MIN_LENGTH
        assert random_line.SPEED_RANGE[0] <= task.timing.speed <= random_line.SPEED_RANGE[1]
        assert _goal_reached(ik, path, q0), seed
        probe.qpos[:] = q0
        mujoco.mj_kinematics(env.model, probe)
        mujoco.mj_collision(env.model, probe)
        assert probe.ncon == 0


def _goal_reached(ik: CompiledIK, path, q0: np.ndarray) -> bool:
    """Whether the Newton IK reaches the goal from the start configuration turned about the base by the line's
    sweep (below 180 deg, so the wrapped azimuth difference), or from the start configuration itself."""
    turn = np.arctan2(path.end[1], path.end[0]) - np.arctan2(path.start[1], path.start[0])
    turned = q0.copy()
    turned[0] += (turn + np.pi) % (2.0 * np.pi) - np.pi
    return ik.reachable_from_any(path.end, path.quat, np.array([turned, q0]), random_line.IK_ITERATIONS)


def test_first_start_returns_the_first_passing_row_or_minus_one():
    env = gym.make("bfr_gym/RandomLine-v3").unwrapped
    limits, chain, q = env._limits, env._chain, np.empty(7)  # type: ignore[attr-defined]
    u = np.random.default_rng(0).random((64, 7))
    k = first_start(u, 0, chain, limits, q)
    assert k > 0  # about 3 % of rows pass
    assert all(first_start(u[i : i + 1], 0, chain, limits, np.empty(7)) == -1 for i in range(k))
    np.testing.assert_allclose(q, limits.start_low + limits.start_range * u[k], rtol=0, atol=0)
    assert first_start(u, 64, chain, limits, q) == -1


def test_first_goal_skips_a_short_line_and_rebuilds_the_drawn_goal():
    env = gym.make("bfr_gym/RandomLine-v3").unwrapped
    for seed in range(50):
        env.reset(seed=seed)
        if np.hypot(*env.task.timing.path.start[:2]) < 0.4:  # type: ignore[attr-defined]
            break
    limits, chain, task = env._limits, env._chain, env.task  # type: ignore[attr-defined]
    path = task.timing.path
    start, rotation, _, _ = forward_kinematics(task.q0, chain)
    quat = quat_from_matrix(rotation)

    def row(point: np.ndarray, sweep: float) -> list[float]:
        """The uniform numbers that draw ``point`` (radius, height) at ``sweep`` [rad] from the start."""
        r, h, sweeps = random_line.RADIUS_RANGE, random_line.HEIGHT_RANGE, random_line.SWEEP_RANGE
        return [
            (np.hypot(*point[:2]) - r[0]) / (r[1] - r[0]),
            (point[2] - h[0]) / (h[1] - h[0]),
            (abs(sweep) - sweeps[0]) / (sweeps[1] - sweeps[0]),
            0.2 if sweep > 0.0 else 0.7,
        ]

    short = row(start, random_line.SWEEP_RANGE[0])  # the start's radius and height 40 deg on: 2 r sin 20 deg < 0.3 m
    turn = np.arctan2(path.end[1], path.end[0]) - np.arctan2(start[1], start[0])
    drawn = row(path.end, (turn + np.pi) % (2.0 * np.pi) - np.pi)
    goal = np.empty(3)
    assert first_goal(np.array([short]), start, rotation, quat, task.q0, chain, limits, 60, goal) == -1
    assert first_goal(np.array([short, drawn]), start, rotation, quat, task.q0, chain, limits, 60, goal) == 1
    np.testing.assert_allclose(goal, path.end, atol=1e-12)
