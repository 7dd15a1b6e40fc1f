"""The contact check of many arms of one robot in one MuJoCo call (the native vector env's).

MuJoCo's ``mj_kinematics`` and ``mj_collision`` cost a few microseconds of computation per arm but, called
from Python once per sub-env, about four times that in the calls themselves. :class:`ContactBatch` compiles
one model holding ``n`` copies of the robot's file side by side, copy ``k`` moved ``k * spacing`` along x,
far enough apart that no geom of one copy can reach another's, and evaluates them all at once.

What it finds equals each arm's own check: a copy keeps every geom, body, exclusion and option of the file,
so within a copy the same pairs are tested; the floor, a horizontal plane of the world body, is kept once
and is infinite for MuJoCo's collision, so each copy meets the same floor (the height of a point does not
depend on the x shift). The shift does round the positions of the copies after the first by about 1e-16 of
the shift (1e-13 m for the 256th), which can decide only a contact closer than that to touching. Files with
other world planes or height fields (which the copies could not share) are not supported
(:meth:`ContactBatch.supports`).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
#: Free space between the farthest reach of two neighbouring copies [m].
CLEARANCE = 1.0


def _world_planes(model: mujoco.MjModel) -> list[int]:
    """The geom ids of the world body's planes."""
    plane = mujoco.mjtGeom.mjGEOM_PLANE
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] == 0 and model.geom_type[g] == plane]


def _shared_planes(model: mujoco.MjModel) -> list[int]:
    """The world body's horizontal planes (geom ids): kept once, every copy meets them."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    up = np.array([0.0, 0.0, 1.0])
    return [g for g in _world_planes(model) if np.array_equal(np.abs(data.geom_xmat[g].reshape(3, 3)[:, 2]), up)]


def _shareable(model: mujoco.MjModel, shared: list[int]) -> bool:
    """Whether ``shared`` (:func:`_shared_planes`) are all the world's planes, each named, and there is no height
    field: :meth:`ContactBatch.supports`."""
    has_hfield = bool(np.any(model.geom_type == mujoco.mjtGeom.mjGEOM_HFIELD))
    return shared == _world_planes(model) and all(model.geom(g).name for g in shared) and not has_hfield


def _reach(model: mujoco.MjModel, planes: list[int]) -> float:
    """A bound on how far from the world origin any geom of the robot can be, in any configuration [m]: the
    chain's offsets added up, plus the farthest geom's offset and bounding radius."""
    chain = float(np.linalg.norm(model.body_pos, axis=1).sum())
    geoms = [g for g in range(model.ngeom) if g not in planes]
    extent = max((float(np.linalg.norm(model.geom_pos[g]) + model.geom_rbound[g]) for g in geoms), default=0.0)
    return chain + extent


def _side_by_side(mjcf: str, planes: list[str], n: int, spacing: float) -> mujoco.MjSpec:
    """The file's model with ``n - 1`` more copies of it, but for the named ``planes``, ``k * spacing`` along x.

    The copies are attached in blocks of powers of two, each block two copies of the one before: attaching into
    a model costs time in the model's size, so one copy at a time took 2.9 s for 256 arms, blocks 0.6 s.
    """
    block = mujoco.MjSpec.from_string(mjcf)
    for name in planes:
        block.delete(block.geom(name))
    blocks, size = {1: block}, 1
    while 2 * size < n:
        doubled = blocks[size].copy()
        doubled.attach(
            blocks[size].copy(), frame=doubled.worldbody.add_frame(pos=[size * spacing, 0.0, 0.0]), prefix=f"b{size}_"
        )
        size *= 2
        blocks[size] = doubled
    spec, placed = mujoco.MjSpec.from_string(mjcf), 1
    for size in sorted(blocks, reverse=True):
        if n - placed >= size:
            spec.attach(
                blocks[size].copy(),
                frame=spec.worldbody.add_frame(pos=[placed * spacing, 0.0, 0.0]),
                prefix=f"arms{placed}_",
            )
            placed += size
    return spec


class ContactBatch:
    """``n`` copies of the robot in ``mjcf`` in one MuJoCo model: :meth:`touching` checks all their contacts.

    Args:
        mjcf: The robot's MJCF text (:attr:`bfr_gym.robot.arm_model.ArmModel.mjcf`).
        n: Number of arms, >= 1.

    Raises:
        ValueError: for a file :meth:`supports` refuses.
    """

    def __init__(self, mjcf: str, n: int) -> None:
        single = mujoco.MjModel.from_xml_string(mjcf)
        planes = _shared_planes(single)
        if not _shareable(single, planes):
            raise ValueError("ContactBatch needs a robot whose world planes are named horizontal floors (no hfield)")
        plane_names = [single.geom(g).name for g in planes]
        spacing = 2.0 * _reach(single, planes) + CLEARANCE
        spec = _side_by_side(mjcf, plane_names, n, spacing)
        spec.dedup_assets()  # one mesh and texture per file, not per copy (64 copies of a mesh robot: 2.3 -> 0.4 s)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.n, self.spacing = n, spacing
        # Each geom's arm, from where it is (copy k lies within spacing / 2 of x = k spacing); -1: a shared plane
        # (the copies' were deleted, so the batch's world planes are the first copy's shared ones).
        mujoco.mj_kinematics(self.model, self.data)
        self._owner = np.rint(self.data.geom_xpos[:, 0] / spacing).astype(np.int64)
        self._owner[_world_planes(self.model)] = -1
        counts = np.bincount(self._owner[self._owner >= 0], minlength=n)
        if self.model.nq != n * single.nq or counts.shape != (n,) or np.any(counts != single.ngeom - len(planes)):
            raise AssertionError(f"the copies of the robot did not compile into {n} arms: geoms per arm {counts}")

    @staticmethod
    def supports(model: mujoco.MjModel) -> bool:
        """Whether copies of ``model`` can share its world: every plane of its world body is a named horizontal
        plane (a floor), and it has no height field."""
        return _shareable(model, _shared_planes(model))

    def touching(self, q: FloatArray) -> BoolArray:
        """Whether arm ``k`` at joint positions ``q[k]`` [rad] (n, nq) touches itself or the floor, (n,)."""
        self.data.qpos[:] = q.reshape(-1)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)
        result = np.zeros(self.n, dtype=np.bool_)
        if self.data.ncon:
            result[self._owner[self.data.contact.geom[: self.data.ncon]].max(axis=1)] = True
        return result


__all__ = ["ContactBatch"]
