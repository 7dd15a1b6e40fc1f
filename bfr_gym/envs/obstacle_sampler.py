"""Where ``ObstacleLine``'s obstacles go: on the zero policy's links, each with evidence that self-motion clears it.

Every test is a MuJoCo query on the env's own model (``mj_geomDistance``; ``mj_collision`` for the witness's own
contacts) and every configuration comes from the compiled kinematics (:func:`bfr_gym.robot.ik.follow_poses_kernel`,
:func:`bfr_gym.robot.self_motion.walk_self_motion`), all in one compiled call (:mod:`bfr_gym.envs.obstacle_draws`).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from bfr_gym.envs.mujoco_calls import contact_count_index, geometry_calls
from bfr_gym.envs.obstacle_draws import (
    OBSTACLE_COUNT,
    POINT_DRAWS,
    POINT_NORMALS,
    POINT_UNIFORMS,
    PROGRESS,
    ROWS,
    SWIVELS,
    WITNESS_MARGIN,
    Placed,
    Probe,
    Scene,
    draw_obstacles,
)
from bfr_gym.envs.obstacles import KINDS, MAX_OBSTACLES, Obstacle, ObstacleWorld, geom_fields, geom_type

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Witness:
    """A joint path that clears every obstacle by 3 cm (``obstacle_draws.WITNESS_CLEARANCE``) at each row, with the
    TCP on the path (once the swing is over), within the joint limits less 5 % of each half range
    (``obstacle_draws.WITNESS_MARGIN``), touching nothing: the sampler's evidence that self-motion can avoid the
    obstacles. Privileged: a planner or a demonstration may use it, a policy that reads only the observation
    cannot.

    Attributes:
        progress: Path parameter ``s`` of each row, (ROWS,).
        configurations: Joint positions at each row [rad], (ROWS, 7): the minimum-norm continuation of the
            path from the start configuration walked ``swivel`` along the self-motion, blended over the first
            :data:`~bfr_gym.envs.obstacle_draws.RAMP` of the path from the zero policy's configurations.
        swivel: The self-motion at the start [rad].
    """

    progress: FloatArray
    configurations: FloatArray
    swivel: float

    def at(self, s: float) -> FloatArray:
        """The configuration at ``s`` [rad] (7,), linear between rows."""
        return np.array([np.interp(s, self.progress, column) for column in self.configurations.T])


class ObstacleSampler:
    """Places obstacles for one env's tasks (:meth:`sample`); holds a probe ``MjData`` of the env's model.

    Args:
        world: The env's obstacle slots (their model is the env's; only :meth:`sample` and
            :meth:`ObstacleWorld.place` write its slots).
        chain: The compiled TCP chain (:func:`bfr_gym.robot.chain.compiled_robot`).
        lower, upper: Joint limits [rad] (7,).
        shoulder: The shoulder centre [m] (3,).
        tcp_site: The TCP site's id in the model; its distance from its body's origin (the tool and flange in any
            orientation) is the tool region's radius about the path without the free position bounds.
    """

    def __init__(
        self,
        world: ObstacleWorld,
        chain: FloatArray,
        lower: FloatArray,
        upper: FloatArray,
        shoulder: FloatArray,
        tcp_site: int,
    ) -> None:
        self.world, self.model = world, world.model
        m = self.model
        self.tool_extent = float(np.linalg.norm(m.site_pos[tcp_site]))
        self.data = mujoco.MjData(m)
        geoms = world.arm_geoms
        contype, conaffinity = world.obstacle_filter
        collides = (m.geom_contype[geoms] & conaffinity) | (contype & m.geom_conaffinity[geoms]) != 0
        spherical = m.geom_type[geoms] == mujoco.mjtGeom.mjGEOM_SPHERE
        margin = WITNESS_MARGIN * 0.5 * (upper - lower)
        self._scene = Scene(
            chain, lower, upper, lower + margin, upper - margin, np.asarray(shoulder, dtype=float),
            geoms, collides, np.where(spherical, 0.0, m.geom_size[geoms, 1]),
            world.slots, np.array([geom_type(kind) for kind in KINDS], dtype=np.int64),
            world.region, tcp_site, contact_count_index(m),
        )  # fmt: skip
        self._bind()
        self._out = Placed(
            np.zeros(MAX_OBSTACLES, np.int64), np.zeros((MAX_OBSTACLES, 3)), np.zeros((MAX_OBSTACLES, 3)),
            np.zeros((MAX_OBSTACLES, 4)), np.zeros((ROWS, 7)),
        )  # fmt: skip

    def _bind(self) -> None:
        """The compiled draws' :class:`Probe`: MuJoCo's functions, the addresses and views of the model and the
        probe data (rebuilt after unpickling: neither pickles)."""
        m, d = self.model, self.data
        self._probe = Probe(
            geometry_calls(), m._address, d._address, d.qpos, d.geom_xpos, d.geom_xmat, d.site_xpos, d.sensordata,
            geom_fields(m), np.zeros(6), np.zeros(9),
        )  # fmt: skip

    def __getstate__(self) -> dict[str, object]:
        return {k: v for k, v in self.__dict__.items() if k != "_probe"}

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._bind()

    def sample(
        self,
        q0: FloatArray,
        start: FloatArray,
        end: FloatArray,
        quat: FloatArray,
        position_caps: FloatArray,
        rng: np.random.Generator,
    ) -> tuple[tuple[Obstacle, ...], Witness] | None:
        """Obstacles for the line ``start``-``end`` [m] (3,; ``start`` the TCP at ``q0`` [rad] (7,)) held at ``quat``
        (4,), with free position bounds of ``position_caps`` [m], and a witness clearing them all, drawn from ``rng``;
        None where no obstacle fits (the caller draws another task), with every slot hidden; otherwise the slots hold
        the obstacles.

        The tool region is the capsule about the line whose radius is the tool's reach in any orientation plus the
        norm of the widest free position bounds (the caps, which the bounds reach on every line: they shrink
        only within half a cap of the goal)."""
        radius = self.tool_extent + float(np.linalg.norm(position_caps))
        count = int(rng.integers(OBSTACLE_COUNT[0], OBSTACLE_COUNT[1] + 1))
        kind_u = rng.random(count)
        points = rng.random((count, POINT_DRAWS, POINT_UNIFORMS))
        normals = rng.standard_normal((count, POINT_DRAWS, POINT_NORMALS))
        out = self._out
        count, chosen = draw_obstacles(
            self._probe, self._scene, q0, start, end, quat, radius, kind_u, points, normals, out
        )
        if count == 0:
            self.world.clear()
            return None
        obstacles = tuple(
            Obstacle(KINDS[int(out.kinds[k])], out.centres[k].copy(), out.quats[k].copy(), out.sizes[k].copy())
            for k in range(count)
        )
        self.world.place(obstacles)
        swivel = (1.0 if chosen % 2 == 0 else -1.0) * SWIVELS[chosen // 2]
        return obstacles, Witness(PROGRESS, out.witness.copy(), swivel)


__all__ = ["ObstacleSampler", "Witness"]
