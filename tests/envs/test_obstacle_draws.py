"""bfr_gym.envs.obstacle_draws: the compiled placement's MuJoCo queries and the witness it picks."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import bfr_gym  # noqa: F401
from bfr_gym.envs.obstacle_draws import (
    CANDIDATE_WITNESSES,
    PROGRESS,
    RAMP,
    SWIVEL_STEP,
    SWIVELS,
    WITNESS_CLEARANCE,
    WITNESS_MARGIN,
    _clear,
    _put,
    _store_arm,
)
from bfr_gym.robot.ik import follow_poses_kernel
from bfr_gym.robot.self_motion import walk_self_motion

ID = "bfr_gym/ObstacleLine-v3"


def random_quat(rng):
    """A uniformly random unit quaternion (w, x, y, z): a normalised 4-D Gaussian."""
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


@pytest.fixture(scope="module")
def env():
    return gym.make(ID).unwrapped


def test_a_written_geom_has_the_pose_mujocos_kinematics_gives_it(env):
    env.reset(seed=0)
    sampler = env._sampler
    probe, slot = sampler._probe, int(env.world.slots[3])
    rng = np.random.default_rng(1)
    for geom_type in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_BOX):
        size, centre = rng.uniform(0.02, 0.1, 3), rng.uniform(-0.5, 0.5, 3)
        _put(probe, slot, int(geom_type), size, centre, random_quat(rng))
        written = sampler.data.geom_xpos[slot].copy(), sampler.data.geom_xmat[slot].copy()
        mujoco.mj_kinematics(env.model, sampler.data)
        np.testing.assert_array_equal(sampler.data.geom_xpos[slot], written[0])
        np.testing.assert_array_equal(sampler.data.geom_xmat[slot], written[1])
        assert env.model.geom_type[slot] == geom_type
    env.world.clear()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1), margin=st.sampled_from([0.0, 0.03, 0.05, 0.2]))
def test_the_clearance_test_is_mujocos_distance_bounding_spheres_or_not(env, seed, margin):
    """:func:`_clear` skips pairs whose bounding spheres are far apart and decides as MuJoCo's distances would."""
    env.reset(seed=seed % 1000)
    sampler, rng = env._sampler, np.random.default_rng(seed)
    probe, scene, slot, data = sampler._probe, sampler._scene, int(env.world.slots[3]), sampler.data
    data.qpos[:] = rng.uniform(env.lower_limits, env.upper_limits)
    mujoco.mj_kinematics(env.model, data)
    n = scene.arm_geoms.size
    xpos, xmat = np.empty((n, 3)), np.empty((n, 9))
    _store_arm(probe, scene, xpos, xmat)
    link = scene.arm_geoms[rng.integers(n)]
    centre = data.geom_xpos[link] + rng.normal(size=3) * 0.15
    _put(probe, slot, int(mujoco.mjtGeom.mjGEOM_BOX), rng.uniform(0.03, 0.1, 3), centre, random_quat(rng))
    distances = [
        mujoco.mj_geomDistance(env.model, data, int(g), slot, margin, None)
        for g, touches in zip(scene.arm_geoms, scene.collides, strict=True)
        if touches
    ]
    assert _clear(probe, scene, xpos, xmat, slot, margin) == (min(distances) >= margin)
    env.world.clear()


def _candidate(base, task, j):
    """Candidate witness ``j`` computed independently of the kernel: rows within the band and touching nothing,
    or None."""
    q0, chain, path = task.q0, base._chain, task.timing.path
    positions = np.array([path.position(s) for s in PROGRESS])
    quats = np.tile(path.quat, (PROGRESS.size, 1))
    steps = round(SWIVELS[j // 2] / SWIVEL_STEP)
    start = walk_self_motion(q0, chain, (1.0 if j % 2 == 0 else -1.0) * SWIVEL_STEP, steps)[steps]
    zero = follow_poses_kernel(chain, positions, quats, q0, 8)
    swung = follow_poses_kernel(chain, positions, quats, start, 8)
    weight = np.minimum(1.0, PROGRESS / RAMP)[:, None]
    rows = np.where(weight >= 1.0, swung, (1.0 - weight) * zero + weight * swung)
    margin = WITNESS_MARGIN * 0.5 * (base.upper_limits - base.lower_limits)
    if np.any(rows <= base.lower_limits + margin) or np.any(rows >= base.upper_limits - margin):
        return None
    return rows


@pytest.mark.parametrize("seed", range(6))
def test_the_episodes_witness_is_the_first_candidate_that_clears_every_obstacle(env, seed):
    env.reset(seed=seed)
    probe = mujoco.MjData(env.model)
    first = None
    for j in range(CANDIDATE_WITNESSES):
        rows = _candidate(env, env.task, j)
        if rows is None:
            continue
        clears = True
        for q in rows:
            probe.qpos[:] = q
            mujoco.mj_kinematics(env.model, probe)
            mujoco.mj_collision(env.model, probe)
            clears &= probe.ncon == 0 and env.world.distances(probe)[0].min() >= WITNESS_CLEARANCE
        if clears:
            first = j
            np.testing.assert_allclose(env.witness.configurations, rows, atol=1e-12)
            break
    assert first is not None
    assert env.witness.swivel == (1.0 if first % 2 == 0 else -1.0) * SWIVELS[first // 2]
