"""``bfr_gym/RandomPath-v2``: a new line, arc or spline every episode, with a changing tool orientation."""

from __future__ import annotations

from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.rotations import matrix_from_quat
from bfr_gym.curves import ArcPath, OrientationProfile, SplinePath
from bfr_gym.envs.base import BoundedRedundancyEnv
from bfr_gym.envs.path_draws import ARC_POINTS, PATH_DRAW_SIZE, first_path
from bfr_gym.envs.random_line import (
    IK_ITERATIONS,
    SPEED_RANGE,
    draw_start,
    free_axes_and_caps,
    line_limits,
    uniform_from,
)
from bfr_gym.envs.task import Task, make_region
from bfr_gym.errors import ConfigurationError
from bfr_gym.paths import SmoothTiming
from bfr_gym.robot.chain import compiled_robot, forward_kinematics

FloatArray = NDArray[np.float64]

#: Largest change of the tool orientation from the path's start to its end [rad].
MAX_TURN: Final = np.radians(40.0)
MAX_LENGTH: Final = 1.2  # [m]: at the slowest speed the longest path lasts 16 s
ACCELERATION_RANGE: Final = (0.2, 0.6)  # [m/s^2]
#: Paths drawn from each start configuration before a new one is drawn.
PATHS_PER_START: Final = 8
MAX_ATTEMPTS: Final = 2000


class ToolFrame:
    """The task frame that turns with the tool: the path's orientation at ``s`` (a class, so that it pickles)."""

    def __init__(self, path: ArcPath | SplinePath) -> None:
        self.path = path

    def __call__(self, s: float) -> FloatArray:
        frame: FloatArray = self.sample(np.array([s]))[0]
        return frame

    def sample(self, s: FloatArray) -> FloatArray:
        """The frames at each of ``s`` (n,), (n, 3, 3), in one call (the path's orientations alone)."""
        return matrix_from_quat(self.path.orientation.quaternions(s))


class RandomPathEnv(BoundedRedundancyEnv):
    """Follow a random line, circular arc or spline while the tool turns, with a random free region.

    ## Description
    As :class:`bfr_gym.envs.random_line.RandomLineEnv`, with more kinds of path. Each ``reset`` draws, from
    the env's ``np_random``:

    * The start configuration and P1, as RandomLine's: uniform within the joint limits less 5 % of each
      joint's half range at each end, collision-free, with the TCP 0.3-0.7 m from the base axis and 0.2-0.7 m
      high and the tool axis within 45 deg of straight down. Its TCP pose is the path's start.
    * The kind: line, arc or spline, equally likely.
    * P2 with radius 0.3-0.7 m and height 0.2-0.7 m, uniform, 40-150 deg round the base from P1, either way;
      an arc passes through a third point, and a spline through two more, at even azimuths between them with
      radius and height drawn the same way.
    * Tool orientation: at P1 the start configuration's; at P2 that turned by up to 40 deg about a uniform
      axis, smoothly interpolated between (zero angular velocity at the ends).
    * Timing: cruise speed 0.08-0.16 m/s, trapezoidal with acceleration 0.2-0.6 m/s^2, so the path starts
      and ends at rest.
    * Free axes and bounds as RandomLine's, in the tool frame, which turns with the tool.
    * Rejected (then another path from the same start, a new start after 8): paths shorter than 0.3 m or
      longer than 1.2 m, passing closer than 0.2 m to the base axis or below 0.1 m, or with a wrist centre out
      of the arm's reach at any of 17 points along the path; and paths whose end pose inverse kinematics does
      not reach within the limits from the start configuration turned by the sweep about the base, or from
      the start configuration itself. These tests run compiled (:mod:`bfr_gym.envs.path_draws`).

    ## Action Space, Observation Space, Rewards
    As ``RandomLine-v3``.

    ## Starting State
    Drawn as above; the same seed gives the same task.

    ## Episode End
    As ``RandomLine-v3``; ``max_episode_steps`` is 450 at 25 Hz (the longest path lasts about 16 s).

    ## Arguments
    As ``RandomLine-v3``, including ``robot``.

    ## Version History
    * v2: the start configuration is drawn first and the path starts at its TCP pose, as in ``RandomLine-v2``
      (v1 drew the path first and searched for a start by inverse kinematics from 12 random seeds, about 30
      draws and 30 ms a reset; v2 draws about 6 paths, tested in one compiled call, a reset in under 2 ms);
      so the tool's tilt and spin at P1 follow from the start configuration. A spline's length is the
      Gauss-Legendre integral of its speed (v1: a polyline of 2001 points, up to about 1e-7 shorter, relative),
      and the curves are evaluated compiled: the same poses to rounding (1e-16). Other tasks per seed.
    * v1: the dynamic plant feeds the nominal model's inverse dynamics forward (gravity included, within the
      effort limits) and its servo reference moves within each control period; kwargs ``feedback``,
      ``mass_scale``, ``servo_gain_scale``. Kinematic-plant rollouts are unchanged (the golden rollouts replay).
    * v0: initial release.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._chain = compiled_robot(self.kinematics).chain
        self._limits = line_limits(self)._replace(max_length=MAX_LENGTH)

    def _make_task(self) -> Task:
        rng, q0 = self.np_random, np.empty(7)
        for _ in range(MAX_ATTEMPTS):
            if not draw_start(rng, self._chain, self._limits, self._collision_free, q0):
                continue
            start, first, _, _ = forward_kinematics(q0, self._chain)
            draws, turn_axes = rng.random((PATHS_PER_START, PATH_DRAW_SIZE)), rng.normal(size=(PATHS_PER_START, 3))
            points, keys = np.empty((4, 3)), np.empty((2, 4))
            k, count = first_path(
                draws, turn_axes, start, first, q0, MAX_TURN, self._chain, self._limits, IK_ITERATIONS, points, keys
            )
            if k >= 0:
                return self._task(rng, q0.copy(), points[:count], keys)
        raise ConfigurationError(f"no feasible random task found in {MAX_ATTEMPTS} draws")

    def _task(self, rng: np.random.Generator, q0: FloatArray, points: FloatArray, keys: FloatArray) -> Task:
        """The task along the path through ``points`` (m, 3) [m] turning from ``keys[0]`` to ``keys[1]`` (2, 4), with
        its timing and free region drawn from ``rng``."""
        orientation = OrientationProfile(keys)
        arc = len(points) == ARC_POINTS
        path = ArcPath(points[0], points[1], points[2], orientation) if arc else SplinePath(points, orientation)
        v = rng.random(8)
        timing = SmoothTiming(path, uniform_from(v[0], *SPEED_RANGE), uniform_from(v[1], *ACCELERATION_RANGE))
        axes, caps = free_axes_and_caps(v[2:], rng)
        return Task(timing, make_region(axes, caps, timing, shrink_to_goal=True, frame=ToolFrame(path)), q0)
