"""``bfr_gym/RandomPath-v1``: a new line, arc or spline every episode, with a changing tool orientation."""

from __future__ import annotations

from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from bfr_gym.control.region import AXIS_NAMES
from bfr_gym.core.rotations import axis_angle_matrix, matrix_from_quat, quat_from_matrix, rotation_about
from bfr_gym.curves import ArcPath, OrientationProfile, SplinePath
from bfr_gym.envs.base import BoundedRedundancyEnv
from bfr_gym.envs.observation import joint_margins
from bfr_gym.envs.random_line import (
    FREE_PROBABILITY,
    HEIGHT_RANGE,
    MAX_TILT,
    MIN_AXIS_CLEARANCE,
    MIN_LENGTH,
    MIN_START_MARGIN,
    POSITION_CAP_RANGE,
    RADIUS_RANGE,
    ROTATION_CAP_RANGE,
    SPEED_RANGE,
    SWEEP_RANGE,
)
from bfr_gym.envs.task import Task, make_region
from bfr_gym.errors import ConfigurationError
from bfr_gym.paths import SmoothTiming
from bfr_gym.robot.ik import CompiledIK

FloatArray = NDArray[np.float64]

#: Path kinds, drawn with equal probability.
PATH_KINDS: Final = ("line", "arc", "spline")
#: Interior via-points of a spline (at even azimuths between its ends).
SPLINE_VIA_POINTS: Final = 2
#: Largest change of the tool orientation from the path's start to its end [rad].
MAX_TURN: Final = np.radians(40.0)
MAX_LENGTH: Final = 1.2  # [m]: at the slowest speed the longest path lasts 16 s
ACCELERATION_RANGE: Final = (0.2, 0.6)  # [m/s^2]
#: Points along the path whose wrist centre must be within reach (a necessary test before any IK).
REACH_SAMPLES: Final = 17
IK_SEEDS: Final = 12
MAX_DRAWS: Final = 2000
#: Start configurations closer than this (max abs joint difference) count as the same branch [rad].
DISTINCT_BRANCH: Final = 0.2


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

    * The kind: line, arc or spline, equally likely.
    * P1 and P2 with radius 0.3-0.7 m and height 0.2-0.7 m, uniform, 40-150 deg apart about the base; an
      arc passes through a third point, and a spline through two more, at even azimuths between them with
      radius and height drawn the same way.
    * Tool orientation: at P1 pointing down, tilted by up to 45 deg towards a uniform azimuth and spun
      uniformly about its axis; at P2 that
      turned by up to 40 deg about a uniform axis, smoothly interpolated between (zero angular velocity at
      the ends).
    * Timing: cruise speed 0.08-0.16 m/s, trapezoidal with acceleration 0.2-0.6 m/s^2, so the path starts
      and ends at rest.
    * Free axes and bounds as RandomLine's, in the tool frame, which turns with the tool.
    * Rejected: paths shorter than 0.3 m or longer than 1.2 m, passing closer than 0.2 m to the base axis
      or below 0.1 m, or with a wrist centre out of the arm's reach at any of 17 points along the path; then
      the start configuration: inverse kinematics at P1 from 12 uniform seeds, one of the distinct solutions
      (null-space branches) within the limits, collision-free and with every normalised joint margin above
      0.05, chosen uniformly; and the goal pose must be reachable from it or from the other solutions.

    ## Action Space, Observation Space, Rewards
    As ``RandomLine-v3``.

    ## Starting State
    One of the distinct inverse-kinematics solutions at P1 described above, drawn uniformly; the same seed gives
    the same task.

    ## Episode End
    As ``RandomLine-v3``; ``max_episode_steps`` is 450 at 25 Hz (the longest path lasts about 16 s).

    ## Arguments
    As ``RandomLine-v3``, including ``robot``.

    ## Version History
    * v1: the dynamic plant feeds the nominal model's inverse dynamics forward (gravity included, within the
      effort limits) and its servo reference moves within each control period; kwargs ``feedback``,
      ``mass_scale``, ``servo_gain_scale``. Kinematic-plant rollouts are unchanged (the golden rollouts replay).
    * v0: initial release.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._ik = CompiledIK(self.kinematics)

    def _make_task(self) -> Task:
        rng = self.np_random
        for _ in range(MAX_DRAWS):
            task = self._draw(rng)
            if task is not None:
                return task
        raise ConfigurationError(f"no feasible random task found in {MAX_DRAWS} draws")

    def _draw(self, rng: np.random.Generator) -> Task | None:
        kind = PATH_KINDS[int(rng.integers(len(PATH_KINDS)))]
        azimuth, tilt_direction, spin = rng.uniform(-np.pi, np.pi, size=3)
        tilt_axis = np.array([np.cos(tilt_direction), np.sin(tilt_direction), 0.0])
        first = axis_angle_matrix(tilt_axis, rng.uniform(0.0, MAX_TILT)) @ rotation_about("y", np.pi)
        first = first @ rotation_about("z", spin)
        turn_axis = rng.normal(size=3)
        last = axis_angle_matrix(turn_axis / np.linalg.norm(turn_axis), rng.uniform(0.0, MAX_TURN)) @ first
        orientation = OrientationProfile([quat_from_matrix(first), quat_from_matrix(last)])

        sweep = rng.uniform(*SWEEP_RANGE) * rng.choice([-1.0, 1.0])
        interior = {"line": 0, "arc": 1, "spline": SPLINE_VIA_POINTS}[kind]
        fractions = np.linspace(0.0, 1.0, interior + 2)
        points = np.array(
            [
                [r * np.cos(azimuth + f * sweep), r * np.sin(azimuth + f * sweep), z]
                for f, r, z in zip(
                    fractions,
                    rng.uniform(*RADIUS_RANGE, size=fractions.size),
                    rng.uniform(*HEIGHT_RANGE, size=fractions.size),
                    strict=True,
                )
            ]
        )
        try:
            path: ArcPath | SplinePath = (
                ArcPath(points[0], points[1], points[2], orientation)
                if kind == "arc"
                else SplinePath(points, orientation)
            )
        except ConfigurationError:  # degenerate draws (points on one line, too close)
            return None
        if not MIN_LENGTH <= path.length <= MAX_LENGTH:
            return None
        s = np.linspace(0.0, 1.0, REACH_SAMPLES)
        positions, quats, _ = path.sample(s)
        if np.linalg.norm(positions[:, :2], axis=1).min() < MIN_AXIS_CLEARANCE or positions[:, 2].min() < 0.1:
            return None
        rotations = np.ascontiguousarray(matrix_from_quat(quats))  # one call: per quaternion it cost 35 us
        if not all(self.reach.wrist_reachable(p, r) for p, r in zip(positions, rotations, strict=True)):
            return None
        timing = SmoothTiming(path, rng.uniform(*SPEED_RANGE), rng.uniform(*ACCELERATION_RANGE))

        free = rng.uniform(size=6) < np.array(FREE_PROBABILITY)
        axes = tuple(name for name, is_free in zip(AXIS_NAMES, free, strict=True) if is_free)
        caps = np.array(
            [rng.uniform(*(POSITION_CAP_RANGE if a in ("x", "y", "z") else ROTATION_CAP_RANGE)) for a in axes]
        )
        seeds = rng.uniform(self.lower_limits, self.upper_limits, size=(IK_SEEDS, 7))
        starts = self._start_configurations(seeds, points[0], quat_from_matrix(first))
        if not starts:
            return None
        q0 = starts[int(rng.integers(len(starts)))]
        if not self._ik.reachable_from_any(points[-1], quat_from_matrix(last), np.array([q0, *starts]), 60):
            return None
        return Task(timing, make_region(axes, caps, timing, shrink_to_goal=True, frame=ToolFrame(path)), q0)

    def _start_configurations(self, seeds: FloatArray, position: FloatArray, quat: FloatArray) -> list[FloatArray]:
        """Distinct, collision-free IK solutions at the path start (``quat`` (w, x, y, z)) from ``seeds``
        (IK_SEEDS, 7), with margin to every limit."""
        found: list[FloatArray] = []
        converged, solutions = self._ik.batch(position, quat, seeds, max_iterations=60)
        for ok, q in zip(converged, solutions, strict=True):
            if not ok:
                continue
            if joint_margins(q, self.lower_limits, self.upper_limits).min() < MIN_START_MARGIN:
                continue
            if any(np.abs(q - other).max() < DISTINCT_BRANCH for other in found):
                continue
            if self._collision_free(q):
                found.append(q)
        return found
