"""Static obstacles in the arm's world: MuJoCo geoms placed anew each episode, and the arm's distances to them.

A model gets :data:`MAX_OBSTACLES` geom slots on the world body (:func:`with_obstacle_slots`); an episode fills
some of them (:meth:`ObstacleWorld.place`) and hides the rest (no contacts, fully transparent, far away). They are
real geoms, so MuJoCo's contact check (the plants' ``mj_collision``) and its renderer see them, and every
distance is MuJoCo's own ``mj_geomDistance`` between an arm geom and an obstacle geom: no geometry is written
here but a shape's bounding sphere and box (:func:`write_shape`, which the sampler's compiled draws call too).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Final, Literal, NamedTuple

import mujoco
import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.jit import jit
from bfr_gym.envs.mujoco_calls import add_contact_count, geometry_calls

FloatArray = NDArray[np.float64]
ObstacleKind = Literal["sphere", "capsule", "box"]

#: Most obstacles an episode can hold (geom slots in the model).
MAX_OBSTACLES: Final = 4
KINDS: Final[tuple[ObstacleKind, ...]] = ("sphere", "capsule", "box")
#: Distance beyond which the arm's sensors see no obstacle [m]: ``mj_geomDistance``'s ``distmax``.
DETECTION_DISTANCE: Final = 0.3
#: Where a hidden slot waits [m]: beyond any arm's reach.
PARKED: Final = (0.0, 0.0, -100.0)
OBSTACLE_RGBA: Final = (0.55, 0.2, 0.75, 0.85)
SLOT_PREFIX: Final = "obstacle"
#: A hidden capsule (never in contacts, never drawn) that the sampler sets to the tool region about the path, so
#: that MuJoCo measures an obstacle's distance from it.
REGION_GEOM: Final = "tool_region"
_SPHERE: Final = int(mujoco.mjtGeom.mjGEOM_SPHERE)
_CAPSULE: Final = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
_GEOM_TYPES: Final = {
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "box": mujoco.mjtGeom.mjGEOM_BOX,
}


class GeomFields(NamedTuple):
    """Numpy views of a model's geom fields that an obstacle's shape sets: ``geom_type``, ``geom_size``,
    ``geom_pos``, ``geom_quat``, ``geom_rbound`` and ``geom_aabb`` (written in place)."""

    type: NDArray[np.int32]
    size: FloatArray
    pos: FloatArray
    quat: FloatArray
    rbound: FloatArray
    aabb: FloatArray


def geom_fields(model: mujoco.MjModel) -> GeomFields:
    """:class:`GeomFields` of ``model``."""
    m = model
    return GeomFields(m.geom_type, m.geom_size, m.geom_pos, m.geom_quat, m.geom_rbound, m.geom_aabb)


@jit
def write_shape(
    fields: GeomFields, geom: int, geom_type: int, size: FloatArray, centre: FloatArray, quat: FloatArray
) -> None:
    """Write a sphere, capsule or box (MuJoCo's ``geom_type``, ``geom_size`` [m], centre [m] (3,), orientation
    (w, x, y, z) (4,)) into geom ``geom``, with MuJoCo's bounding sphere and box, which the compiler computes only
    for the geoms a file declares."""
    fields.type[geom] = geom_type
    fields.size[geom] = size
    fields.pos[geom] = centre
    fields.quat[geom] = quat
    r, h = size[0], size[1]
    if geom_type == _SPHERE:
        fields.rbound[geom] = r
        half = (r, r, r)
    elif geom_type == _CAPSULE:
        fields.rbound[geom] = r + h
        half = (r, r, r + h)
    else:  # a box
        fields.rbound[geom] = math.sqrt(size[0] ** 2 + size[1] ** 2 + size[2] ** 2)
        half = (size[0], size[1], size[2])
    for i in range(3):
        fields.aabb[geom, i] = 0.0
        fields.aabb[geom, 3 + i] = half[i]


def geom_type(kind: ObstacleKind) -> int:
    """MuJoCo's geom type of an obstacle kind."""
    return int(_GEOM_TYPES[kind])


@dataclass(frozen=True)
class Obstacle:
    """One static obstacle, in MuJoCo's geom conventions.

    Attributes:
        kind: ``"sphere"``, ``"capsule"`` (axis along its local z) or ``"box"``.
        position: Centre in the world [m] (3,).
        quat: World from obstacle frame, unit quaternion (w, x, y, z) (4,).
        size: MuJoCo's ``geom_size`` [m] (3,): sphere ``(r, 0, 0)``, capsule ``(r, half length, 0)``, box half sizes.
    """

    kind: ObstacleKind
    position: FloatArray
    quat: FloatArray
    size: FloatArray


def with_obstacle_slots(mjcf: str) -> mujoco.MjModel:
    """The robot file's model with :data:`MAX_OBSTACLES` hidden obstacle slots (geoms ``obstacle0``...), the
    hidden :data:`REGION_GEOM` capsule on the world body and the contact count
    (:func:`~bfr_gym.envs.mujoco_calls.add_contact_count`); contact filtering as the file's first moving geom, so that
    the slots meet the arm as its links meet the floor (geoms of one body, the world's, never meet each other)."""
    spec = mujoco.MjSpec.from_string(mjcf)
    for k in range(MAX_OBSTACLES):
        geom = spec.worldbody.add_geom()
        geom.name = f"{SLOT_PREFIX}{k}"
        geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
        geom.size = [0.05, 0.0, 0.0]
        geom.pos = list(PARKED)
        geom.rgba = [*OBSTACLE_RGBA[:3], 0.0]
    region = spec.worldbody.add_geom()
    region.name, region.type, region.size = REGION_GEOM, mujoco.mjtGeom.mjGEOM_CAPSULE, [0.05, 0.05, 0.0]
    region.pos, region.rgba, region.group = list(PARKED), [0.0, 0.0, 0.0, 0.0], 5
    region.contype = region.conaffinity = 0
    # The mid-phase culls geom pairs by bounding volumes computed once, at compile time, for the slots' parked
    # sizes and places; the broad phase alone reads the bounds that :meth:`ObstacleWorld.place` writes.
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_MIDPHASE
    add_contact_count(spec)
    model: mujoco.MjModel = spec.compile()
    # The compiler marks geoms created without a rotation as sharing their body's (``geom_sameframe``), and
    # ``mj_kinematics`` then ignores the ``geom_quat`` written later: the slots would stay axis-aligned.
    moved = [model.geom(f"{SLOT_PREFIX}{k}").id for k in range(MAX_OBSTACLES)] + [model.geom(REGION_GEOM).id]
    model.geom_sameframe[moved] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE
    return model


class ObstacleWorld:
    """The obstacle slots of one model and the arm geoms they are measured against.

    Args:
        model: A model from :func:`with_obstacle_slots` (its slot fields are written by :meth:`place`).
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.slots = np.array([model.geom(f"{SLOT_PREFIX}{k}").id for k in range(MAX_OBSTACLES)], dtype=np.int64)
        self.region = int(model.geom(REGION_GEOM).id)
        #: Geoms of the moving bodies (the arm's links and tool), in model order: one observation row each.
        self.arm_geoms = np.array([g for g in range(model.ngeom) if model.geom_bodyid[g] != 0], dtype=np.int64)
        first = int(self.arm_geoms[0])
        #: The placed slots' ``(contype, conaffinity)``: the file's first moving geom's.
        self.obstacle_filter = (int(model.geom_contype[first]), int(model.geom_conaffinity[first]))
        self.obstacles: tuple[Obstacle, ...] = ()
        self._fromto = np.zeros(6)
        self.clear()

    def clear(self) -> None:
        """Hide every slot: no obstacle takes part in contacts, distances or pictures."""
        self.place(())

    def place(self, obstacles: tuple[Obstacle, ...]) -> None:
        """Fill the first ``len(obstacles)`` slots (at most :data:`MAX_OBSTACLES`) and hide the others. Takes effect
        at the next ``mj_kinematics`` of any data of this model."""
        if len(obstacles) > MAX_OBSTACLES:
            raise ValueError(f"at most {MAX_OBSTACLES} obstacles, got {len(obstacles)}")
        for k in range(MAX_OBSTACLES):
            self.put(k, obstacles[k] if k < len(obstacles) else None)
        self.obstacles = tuple(obstacles)

    def put(self, slot: int, obstacle: Obstacle | None) -> None:
        """Write ``obstacle`` into slot ``slot``, or hide the slot (None); :attr:`obstacles` is left as it is (the
        sampler tries candidates this way before :meth:`place` records the result)."""
        m, g = self.model, int(self.slots[slot])
        if obstacle is None:
            m.geom_type[g] = mujoco.mjtGeom.mjGEOM_SPHERE
            m.geom_size[g] = (0.05, 0.0, 0.0)
            m.geom_pos[g] = PARKED
            m.geom_rbound[g] = 0.05
            m.geom_aabb[g] = (0.0, 0.0, 0.0, 0.05, 0.05, 0.05)
            m.geom_contype[g] = m.geom_conaffinity[g] = 0
            m.geom_rgba[g] = (*OBSTACLE_RGBA[:3], 0.0)
            return
        write_shape(geom_fields(m), g, geom_type(obstacle.kind), obstacle.size, obstacle.position, obstacle.quat)
        m.geom_contype[g], m.geom_conaffinity[g] = self.obstacle_filter
        m.geom_rgba[g] = OBSTACLE_RGBA

    def distances(self, data: mujoco.MjData) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Per arm geom, MuJoCo's signed distance to the nearest obstacle [m] (capped at
        :data:`DETECTION_DISTANCE`; negative when penetrating), the unit direction from the geom's nearest point
        to the obstacle's in the world (zero beyond the detection distance or at a touch), and the two points
        (n, 6) ``(from, to)`` [m]. ``data`` must hold the current kinematics (``mj_kinematics``)."""
        n = self.arm_geoms.size
        distance, direction, points = np.empty(n), np.empty((n, 3)), np.empty((n, 6))
        measure_obstacles(
            geometry_calls().geom_distance, self.model._address, data._address, self.arm_geoms,
            self.slots[: len(self.obstacles)], DETECTION_DISTANCE, self._fromto, distance, direction, points,
        )  # fmt: skip
        return distance, direction, points

    def nearest(self, data: mujoco.MjData) -> tuple[float, FloatArray | None]:
        """The smallest arm-obstacle distance [m] (:meth:`distances`' cap included) and, when it is within the
        detection distance, its two nearest points ``(from, to)`` [m] (6,); None beyond it."""
        distance, _, points = self.distances(data)
        k = int(np.argmin(distance))
        return float(distance[k]), (points[k] if distance[k] < DETECTION_DISTANCE else None)

    def touching(self, data: mujoco.MjData) -> bool:
        """Whether MuJoCo's last contact check (``mj_collision``) found a contact with an obstacle."""
        if data.ncon == 0 or not self.obstacles:
            return False
        used = self.slots[: len(self.obstacles)]
        contacts = data.contact.geom[: data.ncon]
        return bool(np.isin(contacts, used).any())


@jit
def measure_obstacles(
    geom_distance: Any, model: int, data: int, arm_geoms: NDArray[np.int64], slots: NDArray[np.int64],
    cap: float, fromto: FloatArray, distance: FloatArray, direction: FloatArray, points: FloatArray,
) -> None:  # fmt: skip
    """:meth:`ObstacleWorld.distances` into ``distance`` (n,), ``direction`` (n, 3) and ``points`` (n, 6): per arm
    geom the smallest ``mj_geomDistance`` (``geom_distance``, :func:`~bfr_gym.envs.mujoco_calls.geometry_calls`,
    on the ``mjModel*`` and ``mjData*`` addresses) to the obstacles in ``slots``, below ``cap`` (the queries'
    ``distmax``) [m], its ``(from, to)`` points and the unit direction between them; ``fromto`` (6,) is scratch."""
    for i in range(arm_geoms.shape[0]):
        distance[i] = cap
        points[i] = 0.0
        direction[i] = 0.0
        for k in range(slots.shape[0]):
            d = geom_distance(model, data, arm_geoms[i], slots[k], cap, fromto.ctypes.data)
            if d < distance[i]:
                distance[i] = d
                points[i] = fromto
        g0, g1, g2 = points[i, 3] - points[i, 0], points[i, 4] - points[i, 1], points[i, 5] - points[i, 2]
        length = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        if distance[i] < cap and length > 1e-12:
            # Penetrating geoms: MuJoCo's points swap sides, so the direction to the obstacle is the opposite one.
            sign = -1.0 if distance[i] < 0.0 else 1.0
            direction[i, 0], direction[i, 1] = sign * g0 / length, sign * g1 / length
            direction[i, 2] = sign * g2 / length
