"""``bfr_gym/ObstacleLine-v3``: RandomLine's tasks with static obstacles where the arm's links would pass."""

from __future__ import annotations

from typing import Any, Final, cast

import mujoco
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from bfr_gym.core.jit import jit
from bfr_gym.envs import observation, overlay
from bfr_gym.envs.obstacle_draws import START_CLEARANCE
from bfr_gym.envs.obstacle_sampler import ObstacleSampler, Witness
from bfr_gym.envs.obstacles import DETECTION_DISTANCE, Obstacle, ObstacleWorld
from bfr_gym.envs.obstacles import with_obstacle_slots as _with_obstacle_slots
from bfr_gym.envs.random_line import RandomLineEnv
from bfr_gym.envs.task import Task
from bfr_gym.errors import ConfigurationError

FloatArray = NDArray[np.float64]

MAX_TASK_DRAWS: Final = 200
CLEARANCE_RGBA: Final = (1.0, 0.55, 0.0, 1.0)
CLOSE_RGBA: Final = (1.0, 0.0, 0.0, 1.0)


@jit
def obstacle_features(distance: FloatArray, direction: FloatArray, cap: float) -> NDArray[np.float32]:
    """The observation's obstacle entries (4 n,): each arm geom's distance (n,) [m] over the detection distance
    ``cap`` [m], within [-1, 1], then its direction (n, 3), row by row."""
    n = distance.shape[0]
    features = np.empty(4 * n, dtype=np.float32)
    for i in range(n):
        features[i] = min(max(distance[i] / cap, -1.0), 1.0)
        for j in range(3):
            features[n + 3 * i + j] = direction[i, j]
    return features


class ObstacleLineEnv(RandomLineEnv):
    """Follow a random straight line past 1-4 static obstacles that the arm's links would hit without self-motion.

    ## Description
    Each ``reset`` draws a ``RandomLine-v3`` task and places 1-4 obstacles (uniformly many; each a sphere,
    capsule or box, equally likely, characteristic radius 3-7 cm, uniformly random orientation) where the zero
    policy's (``qdot_n = 0``) links pass: the zero policy's configurations at 25 evenly spaced points of the path
    (the minimum-norm continuation of the path by inverse kinematics, which is what ``qdot_n = 0`` integrates), an
    obstacle on a point of a link geom's axis at one of them from 20 % of the path on, offset by up to its radius,
    until the first configuration beyond a joint limit. Rejected (up to 30 link points per obstacle): points
    nearer than 0.2 m to the shoulder or 0.25 m to the TCP; obstacles nearer than 3 cm to the *tool region*, the
    capsule about the line whose radius is the TCP's distance from the last body's origin (the tool and flange in
    any orientation) plus the norm of the free position bounds' caps; obstacles within 5 cm of the arm at the
    start; and obstacles that no *witness* clears. A witness is a joint path with the TCP on the line: the start
    configuration walked 1 or 2 rad (joint-space arc length, in steps of 0.5 rad) either way along the
    self-motion, continued along the path by minimum-norm inverse kinematics, blended in from the zero policy's
    configurations over the first 15 % of the path; it must stay within the joint limits less 5 % of each half
    range, touch nothing (no self-collision, no floor), and keep 3 cm from every obstacle at all 25 points. Each
    obstacle must leave at least one witness that clears it and all placed before it; the episode's
    :attr:`witness` is the first of them (1 rad before 2 rad, positive before negative). So the path task stays
    feasible for the tool, avoiding the obstacles takes self-motion, and a solution is known to exist on the
    sampled points. A task where no obstacle fits is drawn again. Every distance is MuJoCo's ``mj_geomDistance``,
    and the whole placement runs in one compiled call (:mod:`bfr_gym.envs.obstacle_draws`).

    The obstacles are MuJoCo geoms (``obstacle0``-``obstacle3``; unused slots are hidden): rendered (purple), in
    the contact check, and measured by ``mj_geomDistance``. The pictures also draw the clearance: a line between
    the nearest points of the arm and an obstacle within the detection distance (red within 5 cm).

    ## Action Space
    As ``RandomLine-v3``: ``Box(-1, 1, (7,), float32)``, ``qdot_n = clip(action, -1, 1) * null_space_speed``.

    ## Observation Space
    ``Box(-1, 1, (62 + 4 n,), float32)`` for a robot with ``n`` geoms on moving bodies (8 for the LWR4+: 94):
    RandomLine-v3's 62 entries, then per arm geom, in model order, ``obstacle_distance`` (``n``: the signed
    distance to the nearest obstacle / 0.3 m, 1 beyond the 0.3 m detection distance) and ``obstacle_direction``
    (``3 n``: the unit vector, world frame, from the geom's nearest point to the obstacle's; 0 beyond detection).

    ## Rewards
    As ``RandomLine-v3``: a collision is a failure.

    ## Starting State
    ``RandomLine-v3``'s start configuration (collision-free, every normalised joint margin above 0.05), at least
    5 cm from every obstacle; the same seed gives the same task and obstacles.

    ## Episode End
    As ``RandomLine-v3``; touching an obstacle is a collision, which ends the episode as a failure with
    ``info["cost"] = 1``. ``info["clearance"]`` is the smallest arm-obstacle distance [m] (capped at 0.3 m) and
    ``info["obstacle_contact"]`` whether MuJoCo's contact check found an obstacle contact; ``info["bound_cost"]``
    is the path's part of the cost (1 where a deviation left its bound or tracking tolerance, the ``cost`` of the
    other ids). Contacts are checked
    after every agent step, as the robot's self-collisions are.

    ## Arguments
    As ``RandomLine-v3``, including ``robot``.

    ## Version History
    * v3: the obstacles are drawn and tested in one compiled call, a reset in about 6 ms instead of 17 ms: other
      tasks per seed. The random numbers of an obstacle's candidates are drawn at once; the witness walks the
      self-motion in steps of 0.5 rad (v2: 0.1) and a candidate witness is computed only when a candidate obstacle
      needs it; the witness's clearance is MuJoCo's ``mj_geomDistance`` (v2: ``mj_collision`` with a contact
      margin) and its own contacts are checked once per witness.
    * v2: the dynamic plant feeds the nominal model's inverse dynamics forward (gravity included, within the
      effort limits) and its servo reference moves within each control period; kwargs ``feedback``,
      ``mass_scale``, ``servo_gain_scale``. Kinematic-plant rollouts are unchanged (the golden rollouts replay).
    * v1: obstacles are kept only where a witness clears them (v0 asked that a walk along the self-motion clear
      each obstacle at the one configuration it was placed at, and its search planner left 6.6 % of held-out tasks
      unsolved, most at joint limits); configurations by inverse kinematics at 25 path points instead of a rollout
      of the zero policy; the tool region's distance is MuJoCo's to a capsule (v0 tested the obstacle's bounding
      sphere, which rejected capsules and boxes more often); kinds are drawn per obstacle, not per try;
      orientations are random quaternions; obstacles keep their drawn orientation in the simulation (v0's
      capsules and boxes were simulated axis-aligned: MuJoCo's ``geom_sameframe`` ignored the rotation written);
      ``witness`` is exposed; a reset takes about 15 ms instead of 130-320 ms.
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
        lower, upper = self.lower_limits, self.upper_limits
        self._sampler = ObstacleSampler(self.world, self._chain, lower, upper, self.reach.shoulder, self._site)
        self._witness: Witness | None = None

    def _compile_model(self) -> mujoco.MjModel:
        return _with_obstacle_slots(self.arm.mjcf)

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        """The episode's obstacles."""
        return self.world.obstacles

    @property
    def witness(self) -> Witness | None:
        """The sampler's evidence that self-motion clears the episode's obstacles (privileged: see
        :class:`~bfr_gym.envs.obstacle_sampler.Witness`); None before the first reset."""
        return self._witness

    # -- the task ------------------------------------------------------------------------------------

    def _make_task(self) -> Task:
        # The start configuration is drawn collision-free without the last episode's obstacles; a draw that places
        # none hides the slots again.
        self.world.clear()
        for _ in range(MAX_TASK_DRAWS):
            line = self._draw_line()
            if line is None:
                continue
            caps = np.array([c for a, c in zip(line.axes, line.caps, strict=True) if a in ("x", "y", "z")])
            placed = self._sampler.sample(line.q0, line.start, line.end, line.quat, caps, self.np_random)
            if placed is not None:  # in the model already
                self._witness = placed[1]
                return self._task_of(line)
        raise ConfigurationError(f"no task with an obstacle found in {MAX_TASK_DRAWS} draws")

    # -- observation and info --------------------------------------------------------------------------

    def _measure(
        self, cost: float, collision: bool, measured: tuple[NDArray[np.float32], FloatArray] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        obs, info = super()._measure(cost, collision, measured)
        features, info["clearance"], info["obstacle_contact"] = self.obstacle_terms()
        info["bound_cost"] = info["cost"]
        if info["obstacle_contact"]:
            info["cost"] = 1.0
        return np.concatenate([obs, features]), info

    def obstacle_terms(self) -> tuple[NDArray[np.float32], float, bool]:
        """The observation's obstacle entries (4 n,), the clearance [m] and whether an obstacle is touched, from the
        MuJoCo data's current kinematics and contacts (the native vector env calls this for each sub-env)."""
        distance, direction, _ = self.world.distances(self.data)
        features = obstacle_features(distance, direction, DETECTION_DISTANCE)
        return features, float(distance.min()), self.world.touching(self.data)

    def _draw_path(self) -> list[overlay.Shape]:
        """RandomLine's drawing, and the clearance: a line between the nearest points of the arm and an obstacle
        (orange; red within :data:`START_CLEARANCE`), when one is within the detection distance."""
        shapes = super()._draw_path()
        distance, segment = self.world.nearest(self.data)
        if self.task is not None and segment is not None:
            rgba = CLOSE_RGBA if distance < START_CLEARANCE else CLEARANCE_RGBA
            shapes.append(overlay.line(segment[:3], segment[3:], 4.0, rgba))
        return shapes
