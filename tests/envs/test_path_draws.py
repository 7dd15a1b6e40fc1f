"""bfr_gym/envs/path_draws.py: the compiled test of a drawn path agrees with the same tests on the path objects
(the curves, the arm's reach and the inverse kinematics), on every shipped robot."""

import gymnasium as gym
import numpy as np
import pytest

from bfr_gym.core.rotations import matrix_from_quat
from bfr_gym.curves import ArcPath, OrientationProfile, SplinePath
from bfr_gym.envs import path_draws, random_path
from bfr_gym.envs.line_draws import first_start
from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.chain import forward_kinematics
from bfr_gym.robot.ik import CompiledIK

ROBOTS = ("lwr4plus", "iiwa14", "panda")


def _reference(env, points, keys, q0, sweep, is_arc):
    """RandomPath's tests as its docstring states them, on the path objects."""
    limits = env._limits
    try:
        orientation = OrientationProfile(keys)
        path = ArcPath(points[0], points[1], points[2], orientation) if is_arc else SplinePath(points, orientation)
    except ConfigurationError:
        return False
    if not limits.min_length <= path.length <= limits.max_length:
        return False
    positions, quats, _ = path.sample(np.linspace(0.0, 1.0, path_draws.REACH_SAMPLES))
    if np.linalg.norm(positions[:, :2], axis=1).min() < limits.min_axis_clearance:
        return False
    if positions[:, 2].min() < path_draws.MIN_HEIGHT:
        return False
    if not all(env.reach.wrist_reachable(p, r) for p, r in zip(positions, matrix_from_quat(quats), strict=True)):
        return False
    turned = q0.copy()
    turned[0] += sweep
    seeds = [turned, q0] if env.lower_limits[0] < turned[0] < env.upper_limits[0] else [q0]
    return CompiledIK(env.kinematics).reachable_from_any(points[-1], keys[1], np.array(seeds), 60)


@pytest.mark.parametrize("robot", ROBOTS)
def test_the_compiled_test_is_the_tests_on_the_path_objects(robot):
    env = gym.make("bfr_gym/RandomPath-v2", robot=robot).unwrapped
    rng, q0, outcomes, kinds = np.random.default_rng(7), np.empty(7), [], set()
    while len(outcomes) < 150:
        if first_start(rng.random((64, 7)), 0, env._chain, env._limits, q0) < 0:
            continue
        start, first, _, _ = forward_kinematics(q0, env._chain)
        u, axis = rng.random((1, path_draws.PATH_DRAW_SIZE)), rng.normal(size=(1, 3))
        scratch, keys = np.full((4, 3), np.nan), np.empty((2, 4))
        row, returned = path_draws.first_path(
            u, axis, start, first, q0, random_path.MAX_TURN, env._chain, env._limits, 60, scratch, keys
        )
        # The draw is what the docstring says: its kind, from the start pose, at the drawn radii, heights and sweep.
        count = path_draws.POINTS_PER_KIND[int(3 * u[0, 0])]
        points, later = scratch[:count], count - 1
        np.testing.assert_array_equal(points[0], start)
        np.testing.assert_allclose(matrix_from_quat(keys[0]), first, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(points[1:, :2], axis=1), 0.3 + 0.4 * u[0, 1 : 2 * later : 2])
        np.testing.assert_allclose(points[1:, 2], 0.2 + 0.5 * u[0, 2 : 2 * later + 1 : 2])
        turn = np.arccos(np.clip((np.trace(matrix_from_quat(keys[1]) @ first.T) - 1.0) / 2.0, -1.0, 1.0))
        assert turn == pytest.approx(random_path.MAX_TURN * u[0, 9], abs=1e-6)
        sweep = np.radians(40.0) + np.radians(110.0) * u[0, 7]
        sweep = sweep if u[0, 8] < 0.5 else -sweep
        passed = _reference(env, points, keys, q0, sweep, count == 3)
        assert (row, returned) == ((0, count) if passed else (-1, 0))
        outcomes.append(passed)
        kinds.add(count)
    assert 5 <= sum(outcomes) <= 145 and kinds == {2, 3, 4}  # both outcomes and every kind are tested
