"""The batched contact check equals MuJoCo's check of each arm on its own."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from bfr_gym.envs.contacts import ContactBatch
from bfr_gym.robot.catalog import ROBOT_NAMES, load_robot


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_batch_equals_each_arms_own_check(robot):
    mjcf = load_robot(robot).mjcf
    batch = ContactBatch(mjcf, 16)
    single = mujoco.MjModel.from_xml_string(mjcf)
    data = mujoco.MjData(single)
    lower, upper = single.jnt_range[:, 0], single.jnt_range[:, 1]
    rng = np.random.default_rng(0)
    touching = []
    for _ in range(40):  # random configurations: about one in eight touches itself or the floor
        q = rng.uniform(lower, upper, (16, single.nq))
        got = batch.touching(q)
        for k in range(16):
            data.qpos[:] = q[k]
            mujoco.mj_kinematics(single, data)
            mujoco.mj_collision(single, data)
            assert got[k] == (data.ncon > 0), (k, q[k])
            touching.append(got[k])
    assert 0 < sum(touching) < len(touching)


def test_a_mesh_robot_keeps_one_mesh_and_the_same_contacts():
    """A robot file with a mesh: the copies share the one compiled mesh, and their contacts are each arm's own."""
    sphere = np.random.default_rng(1).normal(size=(200, 3))
    vertices = " ".join(f"{x:.6f}" for x in (0.09 * sphere / np.linalg.norm(sphere, axis=1, keepdims=True)).ravel())
    mjcf = (
        load_robot()
        .mjcf.replace("<asset>", f'<asset><mesh name="blob" vertex="{vertices}"/>', 1)
        .replace('<geom name="link3" ', '<geom name="blob" type="mesh" mesh="blob" pos="0 0 0.1"/><geom name="link3" ')
    )
    batch = ContactBatch(mjcf, 8)
    assert batch.model.nmesh == 1
    single = mujoco.MjModel.from_xml_string(mjcf)
    data = mujoco.MjData(single)
    q = np.random.default_rng(2).uniform(single.jnt_range[:, 0], single.jnt_range[:, 1], (8, single.nq))
    for k, touching in enumerate(batch.touching(q)):
        data.qpos[:] = q[k]
        mujoco.mj_kinematics(single, data)
        mujoco.mj_collision(single, data)
        assert touching == (data.ncon > 0)


def test_arms_do_not_reach_each_other():
    batch = ContactBatch(load_robot().mjcf, 3)
    q = np.zeros((3, 7))
    q[:, 1] = 1.5  # every arm stretched out sideways, towards its neighbour
    assert not batch.touching(q).any()
    assert batch.spacing > 2.0


def _with(extra: str) -> mujoco.MjModel:
    mjcf = load_robot().mjcf.replace("<worldbody>", f"<worldbody>{extra}", 1)
    return mujoco.MjModel.from_xml_string(mjcf)


def test_files_whose_world_cannot_be_shared_are_refused():
    assert ContactBatch.supports(mujoco.MjModel.from_xml_string(load_robot().mjcf))
    assert not ContactBatch.supports(_with('<geom name="wall" type="plane" pos="2 0 0" zaxis="-1 0 0" size="1 1 .1"/>'))
    assert not ContactBatch.supports(_with('<geom type="plane" pos="0 0 -1" size="1 1 .1"/>'))  # unnamed
    with pytest.raises(ValueError, match="horizontal"):
        ContactBatch(load_robot().mjcf.replace('<geom name="floor" ', "<geom ", 1), 2)
