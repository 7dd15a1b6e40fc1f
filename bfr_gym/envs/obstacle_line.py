"""``bfr_gym/ObstacleLine-v0``: RandomLine's tasks with static obstacles where the arm's links would pass."""

from __future__ import annotations

from typing import Any, Final, cast

import mujoco
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from bfr_gym.control.controller import BoundedRedundancyController
from bfr_gym.control.loop import advance_kinematic
from bfr_gym.envs import measurement, observation, overlay
from bfr_gym.envs.base import BOUND_TOLERANCE
from bfr_gym.envs.obstacles import DETECTION_DISTANCE, MAX_OBSTACLES, Obstacle, ObstacleWorld, draw_shape
from bfr_gym.envs.obstacles import with_obstacle_slots as _with_obstacle_slots
from bfr_gym.envs.random_line import RandomLineEnv
from bfr_gym.envs.task import Task
from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.chain import forward_kinematics, tcp_jacobian

FloatArray = NDArray[np.float64]

#: Obstacles per task, uniform in this range (inclusive).
OBSTACLE_COUNT: Final = (1, MAX_OBSTACLES)
#: Characteristic radius of an obstacle (:func:`bfr_gym.envs.obstacles.draw_shape`) [m].
OBSTACLE_SCALE: Final = (0.03, 0.07)
#: Smallest distance of every obstacle from every arm geom at the start configuration [m].
START_CLEARANCE: Final = 0.05
#: Free space kept between an obstacle and the region the tool can occupy along the path [m].
TOOL_MARGIN: Final = 0.03
#: An obstacle sits on a link point at least this far from the shoulder and from the TCP [m]: near the shoulder
#: self-motion moves a link too little to dodge, and near the TCP the path pins it.
MIN_SHOULDER_DISTANCE: Final = 0.2
MIN_TCP_DISTANCE: Final = 0.25
#: The zero policy's configurations are taken every this many agent steps, from this share of the path on.
ROLLOUT_STRIDE: Final = 5
EARLIEST: Final = 0.2
PLACEMENT_TRIES: Final = 60
#: An obstacle is kept only where self-motion can clear it: from the configuration it was placed at, a walk along
#: the null vector of the TCP Jacobian (steps of SWIVEL_STEP [rad], at most SWIVEL_REACH in each direction, within
#: the joint limits less WALK_MARGIN) must reach a configuration at least AVOID_CLEARANCE [m] from it.
SWIVEL_STEP: Final = 0.05
SWIVEL_REACH: Final = 1.0
AVOID_CLEARANCE: Final = 0.03
WALK_MARGIN: Final = 0.05
#: Path points at which the tool region is tested (their spacing is added to the margin).
PATH_SAMPLES: Final = 129
MAX_TASK_DRAWS: Final = 200
CLEARANCE_RGBA: Final = (1.0, 0.55, 0.0, 1.0)
CLOSE_RGBA: Final = (1.0, 0.0, 0.0, 1.0)


class ObstacleLineEnv(RandomLineEnv):
    """Follow a random straight line past 1-4 static obstacles that the arm's links would hit without self-motion.

    ## Description
    Each ``reset`` draws a ``RandomLine-v2`` task, rolls the zero policy (``qdot_n = 0``) out on it, and places
    1-4 obstacles (uniformly many; sphere, capsule or box, equally likely, radius 3-7 cm, random orientation)
    where its links pass: each on a point of a link geom at a configuration of that rollout from 20 % of its
    length on, offset by up to its radius, so that the zero policy's link runs into it. Rejected (up to 60 tries
    each): obstacles on link points nearer than 0.2 m to the shoulder or 0.25 m to the TCP; any nearer than
    3 cm (plus the sampling step) to the *tool region*, the balls about the path's points whose radius is the
    TCP's distance from the last body's origin (the tool and flange in any orientation) plus the norm of the free
    position bounds (tested with the obstacle's bounding sphere); obstacles within 5 cm of the arm at the start;
    and obstacles that self-motion cannot clear where they were placed: a walk along the null vector of the TCP
    Jacobian from that configuration (0.05 rad steps, up to 1 rad either way, within the joint limits less 5 %
    of each half range) must come 3 cm clear of it. So the path task stays feasible for the tool, and avoiding
    the obstacles takes self-motion. A task where no obstacle could be placed is drawn again.

    The obstacles are MuJoCo geoms (``obstacle0``-``obstacle3``; unused slots are hidden): rendered (purple), in
    the contact check, and measured by ``mj_geomDistance``. The pictures also draw the clearance: a line between
    the nearest points of the arm and an obstacle within the detection distance (red within 5 cm).

    ## Action Space
    As ``RandomLine-v2``: ``Box(-1, 1, (7,), float32)``, ``qdot_n = clip(action, -1, 1) * null_space_speed``.

    ## Observation Space
    ``Box(-1, 1, (62 + 4 n,), float32)`` for a robot with ``n`` geoms on moving bodies (8 for the LWR4+: 94):
    RandomLine-v2's 62 entries, then per arm geom, in model order, ``obstacle_distance`` (``n``: the signed
    distance to the nearest obstacle / 0.3 m, 1 beyond the 0.3 m detection distance) and ``obstacle_direction``
    (``3 n``: the unit vector, world frame, from the geom's nearest point to the obstacle's; 0 beyond detection).

    ## Rewards
    As ``RandomLine-v2``: a collision is a failure.

    ## Starting State
    ``RandomLine-v2``'s start configuration (collision-free, every normalised joint margin above 0.05), at least
    5 cm from every obstacle; the same seed gives the same task and obstacles.

    ## Episode End
    As ``RandomLine-v2``; touching an obstacle is a collision, which ends the episode as a failure with
    ``info["cost"] = 1``. ``info["clearance"]`` is the smallest arm-obstacle distance [m] (capped at 0.3 m) and
    ``info["obstacle_contact"]`` whether MuJoCo's contact check found an obstacle contact; ``info["bound_cost"]``
    is the path's part of the cost (1 where a deviation left its bound or tracking tolerance, the ``cost`` of the
    other ids). Contacts are checked
    after every agent step, as the robot's self-collisions are.

    ## Arguments
    As ``RandomLine-v2``, including ``robot``.

    ## Version History
    * v0: initial release.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.world = ObstacleWorld(self.model)
        n = self.world.arm_geoms.size
        self.observation_space = cast(
            spaces.Space[NDArray[np.float32]],
            spaces.Box(-1.0, 1.0, shape=(observation.SIZE + 4 * n,), dtype=np.float32),
        )
        tcp = self.model.site("tcp")
        # The tool region's radius about a path point: the TCP's distance from its body's origin.
        self._tool_extent = float(np.linalg.norm(self.model.site_pos[tcp.id]))
        self._shoulder = self.reach.shoulder

    def _compile_model(self) -> mujoco.MjModel:
        return _with_obstacle_slots(self.arm.mjcf)

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        """The episode's obstacles."""
        return self.world.obstacles

    def tool_region_radius(self, task: Task) -> float:
        """Radius of the tool region about each path point [m] (see the class docstring)."""
        position_axes = [i for i, a in enumerate(task.region.axes) if a in ("x", "y", "z")]
        s = np.linspace(0.0, 1.0, PATH_SAMPLES)
        lower, upper = task.region.sample_bounds(s, np.zeros_like(s))
        widest = np.maximum(np.abs(lower), np.abs(upper)).max(axis=0, initial=0.0)
        return self._tool_extent + float(np.linalg.norm(widest[position_axes]))

    # -- the task ------------------------------------------------------------------------------------

    def _make_task(self) -> Task:
        for _ in range(MAX_TASK_DRAWS):
            self.world.clear()  # the start configuration is drawn collision-free without the last episode's
            task = super()._make_task()
            if self._place_obstacles(task):  # placed in the model already
                return task
        raise ConfigurationError(f"no task with an obstacle found in {MAX_TASK_DRAWS} draws")

    def _zero_policy_configurations(self, task: Task) -> FloatArray:
        """The zero policy's configurations every :data:`ROLLOUT_STRIDE` agent steps until the path's end or its
        first stop (a joint limit, a bound stop), (k, 7) [rad]."""
        controller = BoundedRedundancyController.with_gains(
            self.kinematics, task.timing, task.region, self._gains, lookahead=measurement.RATE_HORIZON
        )
        chunk = ROLLOUT_STRIDE * self.control_steps_per_action
        total = round(task.timing.duration / self.control_dt)
        q, zero, rows = task.q0.copy(), np.zeros(7), [task.q0.copy()]
        for first in range(0, total, chunk):
            steps = min(chunk, total - first)
            inputs = controller.inputs_for(first, steps + 1)
            q, _, done, joint, _, stop, _, _ = advance_kinematic(q, first, zero, steps, BOUND_TOLERANCE, inputs)
            if done > 0:
                rows.append(q.copy())
            if joint != 0 or stop:
                break
        return np.array(rows)

    def _place_obstacles(self, task: Task) -> tuple[Obstacle, ...]:
        """Place the obstacles for ``task`` in the model, each tested from the cheapest rejection to the dearest;
        returns them, () if none fits."""
        rng, world = self.np_random, self.world
        configurations = self._zero_policy_configurations(task)
        first = max(1, int(np.ceil(EARLIEST * (len(configurations) - 1))))
        if first >= len(configurations):
            return ()
        path = task.timing.path.sample(np.linspace(0.0, 1.0, PATH_SAMPLES))[0]
        spacing = float(np.linalg.norm(np.diff(path, axis=0), axis=1).max())
        keep_out = self.tool_region_radius(task) + TOOL_MARGIN + 0.5 * spacing
        start = mujoco.MjData(self.model)
        start.qpos[:] = task.q0
        poses: dict[int, tuple[FloatArray, FloatArray, FloatArray]] = {}  # the arm geoms' and TCP's, by row
        count = int(rng.integers(OBSTACLE_COUNT[0], OBSTACLE_COUNT[1] + 1))
        placed: list[Obstacle] = []
        for _ in range(count):
            for _ in range(PLACEMENT_TRIES):
                row = int(rng.integers(first, len(configurations)))
                if row not in poses:
                    poses[row] = self._geom_poses(configurations[row])
                candidate = self._candidate(rng, *poses[row])
                if candidate is None:
                    continue
                if np.linalg.norm(path - candidate.position, axis=1).min() - candidate.bounding_radius < keep_out:
                    continue
                world.place((candidate,))
                mujoco.mj_kinematics(self.model, start)
                if world.distances(start)[0].min() < START_CLEARANCE or not self._avoidable(configurations[row]):
                    continue
                placed.append(candidate)
                break
        world.place(tuple(placed))
        return tuple(placed)

    def _avoidable(self, q: FloatArray) -> bool:
        """Whether a walk along the self-motion from ``q`` [rad] (7,) clears the placed obstacles by
        :data:`AVOID_CLEARANCE` within the joint limits (see :data:`SWIVEL_STEP`)."""
        probe = self._probe_data
        margin = WALK_MARGIN * 0.5 * (self.upper_limits - self.lower_limits)
        low, high = self.lower_limits + margin, self.upper_limits - margin
        for sign in (1.0, -1.0):
            x, previous = q.copy(), None
            for _ in range(round(SWIVEL_REACH / SWIVEL_STEP)):
                p, _, joints, axes = forward_kinematics(x, self._chain)
                n = np.linalg.svd(tcp_jacobian(p, joints, axes))[2][-1]
                n = n if previous is None else n * np.sign(n @ previous)
                previous = n
                x = x + sign * SWIVEL_STEP * n
                if np.any(x < low) or np.any(x > high):
                    break
                probe.qpos[:] = x
                mujoco.mj_kinematics(self.model, probe)
                if self.world.distances(probe)[0].min() >= AVOID_CLEARANCE:
                    return True
        return False

    def _geom_poses(self, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The arm geoms' centres (n, 3) and axes (n, 3), and the TCP (3,), at ``q`` [rad] (7,), world [m]."""
        probe, geoms = self._probe_data, self.world.arm_geoms
        probe.qpos[:] = q
        mujoco.mj_kinematics(self.model, probe)
        axes = probe.geom_xmat[geoms].reshape(-1, 3, 3)[:, :, 2]
        return probe.geom_xpos[geoms].copy(), axes.copy(), probe.site_xpos[self._site].copy()

    def _candidate(
        self, rng: np.random.Generator, centres: FloatArray, axes: FloatArray, tcp: FloatArray
    ) -> Obstacle | None:
        """An obstacle on a random point of a random arm geom's axis (:meth:`_geom_poses`), offset by up to its
        radius; None where that point is too near the shoulder or the TCP."""
        i = int(rng.integers(centres.shape[0]))
        geom = int(self.world.arm_geoms[i])
        spherical = self.model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_SPHERE
        half_length = 0.0 if spherical else float(self.model.geom_size[geom, 1])
        point = centres[i] + rng.uniform(-1.0, 1.0) * half_length * axes[i]
        near_shoulder = np.linalg.norm(point - self._shoulder) < MIN_SHOULDER_DISTANCE
        if near_shoulder or np.linalg.norm(point - tcp) < MIN_TCP_DISTANCE:
            return None
        kind, size, rotation = draw_shape(rng, OBSTACLE_SCALE)
        offset = rng.normal(size=3)
        offset *= rng.uniform(0.0, size[0]) / np.linalg.norm(offset)
        return Obstacle(kind, point + offset, rotation, size)

    # -- observation and info --------------------------------------------------------------------------

    def _measure(
        self, cost: float, collision: bool, measured: tuple[NDArray[np.float32], FloatArray] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        obs, info = super()._measure(cost, collision, measured)
        distance, direction, _ = self.world.distances(self.data)
        contact = self.world.touching(self.data)
        info["clearance"] = float(distance.min())
        info["obstacle_contact"] = contact
        info["bound_cost"] = info["cost"]
        if contact:
            info["cost"] = 1.0
        features = np.concatenate([np.clip(distance / DETECTION_DISTANCE, -1.0, 1.0), direction.ravel()])
        return np.concatenate([obs, features.astype(np.float32)]), info

    def _draw_path(self) -> list[overlay.Shape]:
        """RandomLine's drawing, and the clearance: a line between the nearest points of the arm and an obstacle
        (orange; red within :data:`START_CLEARANCE`), when one is within the detection distance."""
        shapes = super()._draw_path()
        distance, _, points = self.world.distances(self.data)
        nearest = int(np.argmin(distance))
        if self.task is not None and distance[nearest] < DETECTION_DISTANCE:
            rgba = CLOSE_RGBA if distance[nearest] < START_CLEARANCE else CLEARANCE_RGBA
            shapes.append(overlay.line(points[nearest, :3], points[nearest, 3:], 4.0, rgba))
        return shapes
