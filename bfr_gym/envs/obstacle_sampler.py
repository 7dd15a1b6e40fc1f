"""Where ``ObstacleLine``'s obstacles go: on the zero policy's links, each with evidence that self-motion clears it.

Every test is a MuJoCo query on the env's own model (``mj_collision`` with a contact margin, ``mj_geomDistance``)
and every configuration comes from the compiled kinematics (:func:`bfr_gym.robot.ik.follow_poses_kernel`,
:func:`bfr_gym.robot.self_motion.walk_self_motion`), so a reset costs milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import mujoco
import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.rotations import quat_from_matrix
from bfr_gym.envs.obstacles import KINDS, MAX_OBSTACLES, Obstacle, ObstacleWorld, draw_shape
from bfr_gym.envs.task import Task
from bfr_gym.paths import LinePath
from bfr_gym.robot.ik import follow_poses_kernel
from bfr_gym.robot.self_motion import walk_self_motion

FloatArray = NDArray[np.float64]

#: Obstacles per task, uniform in this range (inclusive).
OBSTACLE_COUNT: Final = (1, MAX_OBSTACLES)
#: Characteristic radius of an obstacle (:func:`bfr_gym.envs.obstacles.draw_shape`) [m].
OBSTACLE_SCALE: Final = (0.03, 0.07)
#: Path samples at which configurations are computed and tested, evenly spaced in ``s``.
ROWS: Final = 25
#: The path parameter ``s`` of each row.
PROGRESS: Final = np.linspace(0.0, 1.0, ROWS)
PROGRESS.setflags(write=False)
#: Obstacles sit on the zero policy's links from this share of the path on.
EARLIEST: Final = 0.2
#: An obstacle sits on a link point at least this far from the shoulder and from the TCP [m]: near the shoulder
#: self-motion moves a link too little to dodge, and near the TCP the path pins it.
MIN_SHOULDER_DISTANCE: Final = 0.2
MIN_TCP_DISTANCE: Final = 0.25
#: Smallest distance of every obstacle from every arm geom at the start configuration [m].
START_CLEARANCE: Final = 0.05
#: Free space kept between an obstacle and the region the tool can occupy along the path [m].
TOOL_MARGIN: Final = 0.03
#: Clearance of the witness from every obstacle at every row [m].
WITNESS_CLEARANCE: Final = 0.03
#: Self-motion of the candidate witnesses at the path's start [rad, joint-space arc length], each either way, in
#: the order tried, walked in steps of SWIVEL_STEP.
SWIVELS: Final = (1.0, 2.0)
SWIVEL_STEP: Final = 0.1
#: Share of the path over which a witness swings from the start configuration to its swivel.
RAMP: Final = 0.15
#: Joint limits less this share of each half range bound the witness.
WITNESS_MARGIN: Final = 0.05
#: Candidate link points drawn at once per obstacle, and link points tried per obstacle at most.
POINT_DRAWS: Final = 64
PLACEMENT_TRIES: Final = 30
NEWTON_STEPS: Final = 8


@dataclass(frozen=True)
class Witness:
    """A joint path that clears every obstacle by :data:`WITNESS_CLEARANCE` at each row, with the TCP on the path
    (once the swing is over), within the joint limits less :data:`WITNESS_MARGIN`, touching nothing: the sampler's
    evidence that self-motion can avoid the obstacles. Privileged: a planner or a demonstration may use it, a
    policy that reads only the observation cannot.

    Attributes:
        progress: Path parameter ``s`` of each row, (ROWS,).
        configurations: Joint positions at each row [rad], (ROWS, 7): the minimum-norm continuation of the
            path from the start configuration walked ``swivel`` along the self-motion, blended over the first
            :data:`RAMP` of the path from the zero policy's configurations.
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
        world: The env's obstacle slots (their model is the env's; only :meth:`sample` writes its slots and their
            margins, and it leaves the margins at zero).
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
        self.world, self.model, self.chain = world, world.model, chain
        self.lower, self.upper = lower, upper
        margin = WITNESS_MARGIN * 0.5 * (upper - lower)
        self._inner = (lower + margin, upper - margin)
        self.shoulder, self.tcp_site = shoulder, tcp_site
        self.tool_extent = float(np.linalg.norm(self.model.site_pos[tcp_site]))
        self.data = mujoco.MjData(self.model)
        geoms = world.arm_geoms
        spherical = self.model.geom_type[geoms] == mujoco.mjtGeom.mjGEOM_SPHERE
        self._half_lengths = np.where(spherical, 0.0, self.model.geom_size[geoms, 1])
        self._fromto = np.zeros(6)

    def sample(self, task: Task, rng: np.random.Generator) -> tuple[tuple[Obstacle, ...], Witness] | None:
        """Obstacles for ``task`` and a witness clearing them all, drawn from ``rng``; None where no obstacle fits
        (the caller draws another task). The slots hold the obstacles afterwards."""
        path = task.timing.path
        assert isinstance(path, LinePath), "ObstacleSampler places obstacles about straight lines"
        positions, quats, _ = path.sample(PROGRESS)
        zero = follow_poses_kernel(self.chain, positions, quats, task.q0, NEWTON_STEPS)
        inside = np.all((zero > self.lower) & (zero < self.upper), axis=1)
        last = ROWS - 1 if inside.all() else int(np.argmin(inside)) - 1  # the zero policy stops at a joint limit
        first = int(np.ceil(EARLIEST * (ROWS - 1)))
        if last < first:
            return None
        witnesses = self._witnesses(task.q0, zero, positions, quats)
        if not witnesses:
            return None
        self.world.clear()
        self._set_region(path, task)
        centres, axes, tcp = self._geom_poses(zero[first : last + 1])
        count = int(rng.integers(OBSTACLE_COUNT[0], OBSTACLE_COUNT[1] + 1))
        placed: list[Obstacle] = []
        for _ in range(count):
            found = self._place_one(rng, task.q0, placed, witnesses, (centres, axes, tcp), first)
            if found is None:
                continue
            obstacle, witnesses = found
            placed.append(obstacle)
        self.world.place(tuple(placed))
        if not placed:
            return None
        return tuple(placed), witnesses[0]

    # -- candidates ------------------------------------------------------------------------------------

    def _place_one(
        self,
        rng: np.random.Generator,
        q0: FloatArray,
        placed: list[Obstacle],
        witnesses: list[Witness],
        poses: tuple[FloatArray, FloatArray, FloatArray],
        first: int,
    ) -> tuple[Obstacle, list[Witness]] | None:
        """One more obstacle on a link point of a zero-policy row (``poses``: :meth:`_geom_poses` of the rows from
        ``first`` on) and the witnesses that clear it with the others, or None after :data:`PLACEMENT_TRIES` link
        points."""
        centres, axes, tcp = poses
        rows, n = centres.shape[0], centres.shape[1]
        draws = rng.random((POINT_DRAWS, 3))
        row, geom = (draws[:, 0] * rows).astype(int), (draws[:, 1] * n).astype(int)
        along = (2.0 * draws[:, 2] - 1.0) * self._half_lengths[geom]
        points = centres[row, geom] + along[:, None] * axes[row, geom]
        far = (np.linalg.norm(points - self.shoulder, axis=1) >= MIN_SHOULDER_DISTANCE) & (
            np.linalg.norm(points - tcp[row], axis=1) >= MIN_TCP_DISTANCE
        )
        slot, kind = len(placed), KINDS[int(rng.integers(len(KINDS)))]
        for k in np.flatnonzero(far)[:PLACEMENT_TRIES]:
            size, quat = draw_shape(rng, kind, OBSTACLE_SCALE)
            offset = rng.normal(size=3)
            offset *= rng.uniform(0.0, size[0]) / np.linalg.norm(offset)
            candidate = Obstacle(kind, points[k] + offset, quat, size)
            self.world.put(slot, candidate)
            if not self._clear_of_tool_region(slot) or not self._contact_free(q0, slot, START_CLEARANCE):
                continue
            survivors = [w for w in witnesses if self._witness_clear(w, slot, first + int(row[k]))]
            if survivors:
                return candidate, survivors
        self.world.put(slot, None)
        return None

    def _witnesses(self, q0: FloatArray, zero: FloatArray, positions: FloatArray, quats: FloatArray) -> list[Witness]:
        """The candidate witnesses (see :class:`Witness`) in :data:`SWIVELS`' order that stay within the joint
        limits' inner band."""
        low, high = self._inner
        weight = np.minimum(1.0, PROGRESS / RAMP)[:, None]
        count = round(max(SWIVELS) / SWIVEL_STEP)
        walks = {sign: walk_self_motion(q0, self.chain, sign * SWIVEL_STEP, count) for sign in (1.0, -1.0)}
        witnesses = []
        for swivel in SWIVELS:
            for sign in (1.0, -1.0):
                start = walks[sign][round(swivel / SWIVEL_STEP)]
                swung = follow_poses_kernel(self.chain, positions, quats, start, NEWTON_STEPS)
                rows = (1.0 - weight) * zero + weight * swung
                if np.all(rows > low) and np.all(rows < high):
                    witnesses.append(Witness(PROGRESS, rows, sign * swivel))
        return witnesses

    # -- MuJoCo's tests --------------------------------------------------------------------------------

    def _contact_free(self, q: FloatArray, slot: int, margin: float) -> bool:
        """No contact at ``q`` with obstacle slot ``slot`` counted from ``margin`` [m] away (and none at all)."""
        g = int(self.world.slots[slot])
        self.model.geom_margin[g] = margin
        try:
            self.data.qpos[:] = q
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_collision(self.model, self.data)
            return bool(self.data.ncon == 0)
        finally:
            self.model.geom_margin[g] = 0.0

    def _witness_clear(self, witness: Witness, slot: int, row: int) -> bool:
        """Whether ``witness`` clears slot ``slot`` at every row, the row it was placed at first (the likeliest
        contact)."""
        order = [row, *range(row), *range(row + 1, ROWS)]
        return all(self._contact_free(witness.configurations[k], slot, WITNESS_CLEARANCE) for k in order)

    def _clear_of_tool_region(self, slot: int) -> bool:
        """Whether slot ``slot`` is :data:`TOOL_MARGIN` clear of the tool region (MuJoCo's distance to the capsule
        about the path that :meth:`_set_region` wrote)."""
        mujoco.mj_kinematics(self.model, self.data)
        g, region = int(self.world.slots[slot]), self.world.region
        return bool(mujoco.mj_geomDistance(self.model, self.data, g, region, TOOL_MARGIN, self._fromto) >= TOOL_MARGIN)

    def _set_region(self, path: LinePath, task: Task) -> None:
        """Write the tool region into its hidden capsule: the line, and about it the tool's reach in any
        orientation plus the widest free position bound."""
        position_axes = [i for i, a in enumerate(task.region.axes) if a in ("x", "y", "z")]
        lower, upper = task.region.sample_bounds(PROGRESS, np.zeros(ROWS))
        widest = np.maximum(np.abs(lower), np.abs(upper)).max(axis=0, initial=0.0)
        radius = self.tool_extent + float(np.linalg.norm(widest[position_axes]))
        delta = path.end - path.start
        length = float(np.linalg.norm(delta))
        z = delta / length
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        rotation = np.column_stack([x, np.cross(z, x), z])
        self.world.set_region(0.5 * (path.start + path.end), quat_from_matrix(rotation), radius, 0.5 * length)

    def _geom_poses(self, configurations: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The arm geoms' centres (k, n, 3) and axes (k, n, 3) and the TCP (k, 3) at each of ``configurations``."""
        data, geoms, site = self.data, self.world.arm_geoms, self.tcp_site
        k, n = configurations.shape[0], geoms.size
        centres, axes, tcp = np.empty((k, n, 3)), np.empty((k, n, 3)), np.empty((k, 3))
        for i, q in enumerate(configurations):
            data.qpos[:] = q
            mujoco.mj_kinematics(self.model, data)
            centres[i] = data.geom_xpos[geoms]
            axes[i] = data.geom_xmat[geoms].reshape(-1, 3, 3)[:, :, 2]
            tcp[i] = data.site_xpos[site]
        return centres, axes, tcp
