"""``bfr_gym/ObstacleLine-v3``: where its obstacles lie, what it measures of them, and how a collision ends."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import bfr_gym  # noqa: F401
from bfr_gym.core.rotations import matrix_from_quat
from bfr_gym.envs.obstacle_draws import RAMP, START_CLEARANCE, TOOL_MARGIN, WITNESS_CLEARANCE, WITNESS_MARGIN
from bfr_gym.envs.obstacles import DETECTION_DISTANCE, MAX_OBSTACLES, Obstacle, ObstacleKind, ObstacleWorld
from bfr_gym.robot.kinematics import Kinematics

ID = "bfr_gym/ObstacleLine-v3"


@pytest.fixture(scope="module")
def env():
    return gym.make(ID)


def _segment_distance(points, a, b):
    """Exact distances from ``points`` (n, 3) to the segment ``a``-``b`` [m]."""
    ab = b - a
    t = np.clip((points - a) @ ab / np.dot(ab, ab), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def _surface_points(obstacle, rng, n=4000):
    """``n`` points on the obstacle's surface, world frame [m], from its own definition (not MuJoCo's)."""
    r, h, _ = obstacle.size
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    if obstacle.kind == "sphere":
        local = r * u
    elif obstacle.kind == "capsule":
        local = r * u + np.outer(rng.uniform(-h, h, n), [0.0, 0.0, 1.0])
    else:  # a point of the cube's surface, scaled to the box
        face = np.argmax(np.abs(u), axis=1)
        local = u / np.abs(u[np.arange(n), face])[:, None] * obstacle.size
    return local @ matrix_from_quat(obstacle.quat).T + obstacle.position


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1))
def test_obstacles_stay_out_of_the_tool_region_and_clear_of_the_start(env, seed):
    _, info = env.reset(seed=seed)
    base = env.unwrapped
    task = base.task
    a, b = task.timing.path.position(0.0), task.timing.path.position(1.0)
    tool = np.linalg.norm(base.model.site_pos[base.model.site("tcp").id])
    s = np.linspace(0.0, 1.0, 101)
    lower, upper = task.region.sample_bounds(s, np.zeros_like(s))
    position = [i for i, axis in enumerate(task.region.axes) if axis in "xyz"]
    widest = np.maximum(np.abs(lower), np.abs(upper)).max(axis=0, initial=0.0)[position]
    keep_out = tool + np.linalg.norm(widest) + TOOL_MARGIN  # the tool in any orientation, the free position bounds
    assert 1 <= len(base.obstacles) <= MAX_OBSTACLES
    rng = np.random.default_rng(seed)
    for obstacle in base.obstacles:
        assert _segment_distance(_surface_points(obstacle, rng), a, b).min() >= keep_out - 1e-6
    assert info["clearance"] >= START_CLEARANCE - 1e-9
    assert not info["obstacle_contact"]


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1))
def test_the_witness_clears_every_obstacle_on_the_path_within_the_limits(env, seed):
    env.reset(seed=seed)
    base = env.unwrapped
    witness = base.witness
    task, probe = base.task, mujoco.MjData(base.model)
    margin = WITNESS_MARGIN * 0.5 * (base.upper_limits - base.lower_limits)
    kinematics = Kinematics(base.arm)
    for s, q in zip(witness.progress, witness.configurations, strict=True):
        assert np.all(q > base.lower_limits + margin) and np.all(q < base.upper_limits - margin)
        probe.qpos[:] = q
        mujoco.mj_kinematics(base.model, probe)
        mujoco.mj_collision(base.model, probe)
        assert probe.ncon == 0
        assert base.world.distances(probe)[0].min() >= WITNESS_CLEARANCE - 1e-9
        if s >= RAMP:  # swung: the TCP on the path
            kinematics.update(q)
            np.testing.assert_allclose(kinematics.position(), task.timing.path.position(s), atol=1e-7)


def test_clearance_and_the_observation_are_mujocos_distances(env):
    obs, info = env.reset(seed=5)
    base = env.unwrapped
    m, d = base.model, base.data
    for _ in range(10):
        expected = []
        for g in range(m.ngeom):
            if m.geom_bodyid[g] == 0:
                continue
            nearest = min(
                mujoco.mj_geomDistance(m, d, g, m.geom(f"obstacle{k}").id, DETECTION_DISTANCE, None)
                for k in range(len(base.obstacles))
            )
            expected.append(min(nearest, DETECTION_DISTANCE))
        assert info["clearance"] == pytest.approx(min(expected), abs=1e-12)
        n = len(expected)
        np.testing.assert_allclose(obs[62 : 62 + n], np.clip(np.array(expected) / DETECTION_DISTANCE, -1, 1), atol=1e-6)
        directions = obs[62 + n :].reshape(n, 3)
        norms = np.linalg.norm(directions, axis=1)
        seen = np.array(expected) < DETECTION_DISTANCE
        np.testing.assert_allclose(norms[seen], 1.0, atol=1e-5)
        np.testing.assert_array_equal(norms[~seen], 0.0)
        obs, _, terminated, truncated, info = env.step(np.zeros(7, np.float32))
        if terminated or truncated:
            break


def test_the_zero_policy_runs_into_an_obstacle_which_ends_the_episode_with_cost_one(env):
    collided = 0
    for seed in range(5):
        env.reset(seed=seed)
        terminated = truncated = False
        while not (terminated or truncated):
            _, _, terminated, truncated, info = env.step(np.zeros(7, np.float32))
        if info["obstacle_contact"]:
            collided += 1
            assert terminated and info["collision"] and not info["is_success"]
            assert info["cost"] == 1.0 and info["bound_cost"] == 0.0 and info["clearance"] <= 0.0
    assert collided == 5  # each obstacle sits where the zero policy's links pass


def test_same_seed_same_obstacles_and_hidden_slots_stay_out_of_contacts():
    a, b = gym.make(ID).unwrapped, gym.make(ID).unwrapped
    a.reset(seed=7)
    b.reset(seed=8)
    b.reset(seed=7)
    assert len(a.obstacles) == len(b.obstacles)
    for x, y in zip(a.obstacles, b.obstacles, strict=True):
        assert x.kind == y.kind
        np.testing.assert_array_equal(x.position, y.position)
        np.testing.assert_array_equal(x.size, y.size)
    slots = a.world.slots
    used = len(a.obstacles)
    assert np.all(a.model.geom_contype[slots[used:]] == 0) and np.all(a.model.geom_rgba[slots[used:], 3] == 0)
    assert np.all(a.model.geom_contype[slots[:used]] == 1)


def test_a_placed_obstacle_touching_a_link_is_a_contact():
    """The slots' geoms take part in MuJoCo's contact check where they are put (the mid-phase is off for them)."""
    base = gym.make(ID).unwrapped
    base.reset(seed=0)
    world: ObstacleWorld = base.world
    link = base.model.geom("link4").id
    centre = base.data.geom_xpos[link].copy()
    shapes: tuple[tuple[ObstacleKind, tuple[float, ...]], ...] = (
        ("sphere", (0.05, 0, 0)), ("capsule", (0.03, 0.08, 0)), ("box", (0.04, 0.05, 0.06)),
    )  # fmt: skip
    for kind, size in shapes:
        world.place((Obstacle(kind, centre, np.array([1.0, 0, 0, 0]), np.array(size, float)),))
        mujoco.mj_kinematics(base.model, base.data)
        mujoco.mj_collision(base.model, base.data)
        assert world.touching(base.data), kind
        assert world.distances(base.data)[0].min() < 0.0
    world.clear()
    mujoco.mj_collision(base.model, base.data)
    assert not world.touching(base.data)


@pytest.mark.parametrize("offset", [0.12, 0.09, 0.05])
def test_the_direction_points_at_the_obstacle_whether_clear_or_penetrating(offset):
    """A sphere of 3 cm beside link4 (a 6.5 cm capsule), clear of it at 12 cm and sunk into it at 9 and 5 cm: the
    link's distance is MuJoCo's signed one and its direction points from the link towards the sphere."""
    base = gym.make(ID).unwrapped
    base.reset(seed=0)
    link = base.model.geom("link4").id
    axis = base.data.geom_xmat[link].reshape(3, 3)[:, 2]
    side = np.cross(axis, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    sphere = Obstacle(
        "sphere", base.data.geom_xpos[link] + offset * side, np.array([1.0, 0, 0, 0]), np.array([0.03, 0, 0])
    )
    base.world.place((sphere,))
    mujoco.mj_kinematics(base.model, base.data)
    distance, direction, _ = base.world.distances(base.data)
    row = list(base.world.arm_geoms).index(link)
    assert distance[row] == pytest.approx(offset - base.model.geom_size[link, 0] - 0.03, abs=1e-9)
    assert direction[row] @ side == pytest.approx(1.0, abs=1e-9)


def test_bad_obstacle_counts_are_refused():
    world = gym.make(ID).unwrapped.world
    one = Obstacle("sphere", np.zeros(3), np.array([1.0, 0, 0, 0]), np.array([0.05, 0, 0]))
    with pytest.raises(ValueError, match="at most"):
        world.place((one,) * (MAX_OBSTACLES + 1))
