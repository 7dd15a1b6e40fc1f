"""``bfr_gym/RandomLine-v3``: a new straight-line task every episode."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Final, NamedTuple

import numpy as np
from numpy.typing import NDArray

from bfr_gym.control.region import AXIS_NAMES
from bfr_gym.core.rotations import quat_from_matrix
from bfr_gym.envs.base import BoundedRedundancyEnv
from bfr_gym.envs.line_draws import LineLimits, first_goal, first_start
from bfr_gym.envs.task import Task, make_region
from bfr_gym.errors import ConfigurationError
from bfr_gym.paths import LinePath, PathTiming
from bfr_gym.robot.chain import compiled_robot, forward_kinematics

FloatArray = NDArray[np.float64]

#: Probability that each axis (x, y, z, rx, ry, rz of the tool frame) is free.
FREE_PROBABILITY: Final = (0.4, 0.4, 0.2, 0.4, 0.4, 0.6)
POSITION_CAP_RANGE: Final = (0.01, 0.1)  # [m]
ROTATION_CAP_RANGE: Final = (0.05, 0.6)  # [rad]
MAX_TILT: Final = np.radians(45.0)  # tool axis from straight down [rad]
RADIUS_RANGE: Final = (0.3, 0.7)  # horizontal distance of P1 and P2 from the base axis [m]
HEIGHT_RANGE: Final = (0.2, 0.7)  # [m]
SWEEP_RANGE: Final = (np.radians(40.0), np.radians(150.0))  # azimuth from P1 to P2 about the base [rad]
MIN_LENGTH: Final = 0.3  # [m]
#: Longest line [m]: 11.25 s at the slowest speed, so that every path ends within the 12 s of an episode.
MAX_LENGTH: Final = 0.9
SPEED_RANGE: Final = (0.08, 0.16)  # [m/s]
#: Closest the line may pass to the base axis [m].
MIN_AXIS_CLEARANCE: Final = 0.2
MIN_START_MARGIN: Final = 0.05  # normalised joint margin (``joint_margins``) of the start configuration
#: Start configurations drawn per call; about 3 % pass the pose tests on the LWR4+.
START_CANDIDATES: Final = 64
#: Goals tried per start configuration.
GOAL_CANDIDATES: Final = 8
IK_ITERATIONS: Final = 60
MAX_ATTEMPTS: Final = 2000  # a start and its goals in each; about two in three give a task (LWR4+)


class LineDraw(NamedTuple):
    """A RandomLine task's draws: the start configuration ``q0`` [rad] (7,), its TCP position ``start`` [m] (3,),
    rotation (3, 3) and quaternion ``quat`` (4,), the goal ``end`` [m] (3,), the speed [m/s], the free axes and
    their caps [m, rad]."""

    q0: FloatArray
    start: FloatArray
    rotation: FloatArray
    quat: FloatArray
    end: FloatArray
    speed: float
    axes: tuple[str, ...]
    caps: FloatArray


def uniform_from(u: Any, low: Any, high: Any) -> Any:
    """``rng.uniform(low, high)`` from ``u = rng.random()``: numpy's own expression, so the same bits."""
    return low + (high - low) * u


def free_axes_and_caps(u: FloatArray, rng: np.random.Generator) -> tuple[tuple[str, ...], FloatArray]:
    """The free axes, each free when its entry of ``u`` (6,), uniform in [0, 1), is below its
    :data:`FREE_PROBABILITY`, and their caps [m, rad], drawn from ``rng`` as one ``uniform(*range)`` per free axis
    would draw them, in one call."""
    axes = tuple(name for name, is_free in zip(AXIS_NAMES, u < np.array(FREE_PROBABILITY), strict=True) if is_free)
    w = rng.random(len(axes))
    ranges = [POSITION_CAP_RANGE if a in ("x", "y", "z") else ROTATION_CAP_RANGE for a in axes]
    return axes, np.array([uniform_from(w[j], *r) for j, r in enumerate(ranges)])


def draw_start(
    rng: np.random.Generator,
    chain: FloatArray,
    limits: LineLimits,
    collision_free: Callable[[FloatArray], bool],
    q0: FloatArray,
) -> bool:
    """A start configuration into ``q0`` (7,) [rad]: the first of :data:`START_CANDIDATES` uniform draws that
    passes the pose tests of :func:`first_start` and is ``collision_free``; False if none does."""
    u = rng.random((START_CANDIDATES, 7))
    k = first_start(u, 0, chain, limits, q0)
    while k >= 0 and not collision_free(q0):
        k = first_start(u, k + 1, chain, limits, q0)
    return k >= 0


def line_limits(env: BoundedRedundancyEnv) -> LineLimits:
    """The start and line limits above, for ``env``'s robot (its joint limits and reach)."""
    margin = MIN_START_MARGIN * 0.5 * (env.upper_limits - env.lower_limits)
    return LineLimits(
        env.lower_limits + margin,
        env.upper_limits - env.lower_limits - 2.0 * margin,
        float(np.cos(MAX_TILT)),
        np.array(RADIUS_RANGE),
        np.array(HEIGHT_RANGE),
        np.array(SWEEP_RANGE),
        MIN_LENGTH,
        MAX_LENGTH,
        MIN_AXIS_CLEARANCE,
        env.reach.shoulder,
        env.reach.wrist_in_tcp,
        np.array(env.reach.wrist_range),
        env.lower_limits,
        env.upper_limits,
    )


class RandomLineEnv(BoundedRedundancyEnv):
    """Follow a random straight line with a random tool orientation and a random free region.

    ## Description
    As :class:`bfr_gym.envs.line_tracking.LineTrackingEnv`, but each ``reset`` draws a task from the
    env's ``np_random``:

    * Start configuration: uniform within the joint limits less 5 % of each joint's half range at each end
      (every normalised joint margin above 0.05), collision-free, with the TCP 0.3-0.7 m from the base axis
      and 0.2-0.7 m high and the tool axis within 45 deg of straight down (rejection sampling). Its TCP pose is
      the path start P1 and the tool orientation held along the path; the task frame is this tool frame:
      ``x, y, z`` are the tool's axes (``z`` along the tool), ``rx, ry`` tilt it, ``rz`` spins it.
    * P2: horizontal distance 0.3-0.7 m from the base axis and height 0.2-0.7 m, uniform, 40-150 deg round
      the base from P1, either way (the paper's line sweeps about 127 deg). Rejected: lines shorter than
      0.3 m or longer than 0.9 m or passing closer than 0.2 m to the base axis; lines along which the wrist
      centre leaves the arm's reach of the shoulder anywhere (it moves on a segment: an exact test, and a
      necessary one for spherical wrists, where the elbow alone sets that distance); and goals that inverse
      kinematics does not reach within the limits from the start configuration turned by the sweep about the
      base, or from the start configuration itself (8 goals per start, then a new start).
    * Speed 0.08-0.16 m/s.
    * Free axes: each of x, y, z, rx, ry, rz independently with probability 0.4, 0.4, 0.2, 0.4, 0.4, 0.6
      (so about 5 % of tasks have none). Symmetric caps uniform in 0.01-0.1 m and 0.05-0.6 rad, shrinking
      to zero at the goal as ``min(2 ||p(s) - p(1)||, cap)``.

    Whether the task can be finished is not checked: some need the free region, some defeat the eq. 13
    baseline; that is the headroom for learning.

    ## Action Space
    As ``LineTracking-v2``: ``Box(-1, 1, (7,), float32)``, ``qdot_n = clip(action, -1, 1) * null_space_speed``.

    ## Observation Space
    As ``LineTracking-v2``: ``Box(-1, 1, (62,), float32)`` (table in :mod:`bfr_gym.envs.observation`);
    deviations and bounds are in the tool frame described above.

    ## Rewards
    As ``LineTracking-v2`` (:class:`bfr_gym.envs.reward.RewardWeights`).

    ## Episode End
    As ``LineTracking-v2``; ``max_episode_steps`` is 300 at 25 Hz (12 s; the longest path lasts 11.25 s).

    ## Starting State
    Drawn as above; the same seed gives the same task.

    ## Arguments
    ``robot``, ``tool_length`` [m], ``kp``, ``self_motion_limit``, ``tracking_tolerance``, ``null_space_speed``,
    ``plant``, ``feedback``, ``mass_scale``, ``servo_gain_scale``, ``control_rate``, ``action_rate``,
    ``reward_weights``, ``render_mode``, ``render_size``, as for
    ``LineTracking-v2``.

    ## Version History
    * v3: the dynamic plant feeds the nominal model's inverse dynamics forward (gravity included, within the
      effort limits) and its servo reference moves within each control period; kwargs ``feedback``,
      ``mass_scale``, ``servo_gain_scale``. Kinematic-plant rollouts are unchanged (the golden rollouts replay).
    * v2: the start configuration is drawn first and the path starts at its TCP pose (v1 drew the line and
      searched for a start by inverse kinematics from 12 random seeds): other tasks per seed, a reset in
      about 1 ms instead of 10-20 ms; the tool's tilt and spin now follow from the start configuration; lines
      along which the wrist would leave the arm's reach, and lines longer than 0.9 m (0.75 % of v1's tasks
      were, up to 1.06 m, and 0.1 % lasted more than 11.5 s of an episode's 12), are rejected.
    * v1: non-free axes held within ``tracking_tolerance`` (1 mm / 1 mrad by default) by the exact check of
      the next pose, reported as ``info["tracking_error"]`` and counted in ``cost``; the dynamic plant's
      joints never exceed their velocity or position limits; every info key has one type in every step
      (``joint_limit_reached`` is -1 for none, ``is_success`` is in every step's info); ``step()`` after
      termination raises ``ResetNeeded``; kwargs, actions and ``reset`` options are checked strictly.
    * v0: initial release.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._chain = compiled_robot(self.kinematics).chain
        self._limits = line_limits(self)

    def _make_task(self) -> Task:
        for _ in range(MAX_ATTEMPTS):
            line = self._draw_line()
            if line is not None:
                return self._task_of(line)
        raise ConfigurationError(f"no feasible random task found in {MAX_ATTEMPTS} draws")

    def _draw_line(self) -> LineDraw | None:
        """One attempt at a task's draws from ``np_random``: a start and, from it, a goal, the speed and the free
        axes; None where the start or the goal fails its tests."""
        rng, q0, end = self.np_random, np.empty(7), np.empty(3)
        if not draw_start(rng, self._chain, self._limits, self._collision_free, q0):
            return None
        start, rotation, _, _ = forward_kinematics(q0, self._chain)
        quat = quat_from_matrix(rotation)
        goal_draws = rng.random((GOAL_CANDIDATES, 4))
        if first_goal(goal_draws, start, rotation, quat, q0, self._chain, self._limits, IK_ITERATIONS, end) < 0:
            return None
        # The speed and the free axes, drawn as ``uniform(*SPEED_RANGE)`` and ``uniform(size=6)`` would.
        v = rng.random(7)
        speed = float(uniform_from(v[0], *SPEED_RANGE))
        axes, caps = free_axes_and_caps(v[1:], rng)
        return LineDraw(q0, start, rotation, quat, end, speed, axes, caps)

    @staticmethod
    def _task_of(line: LineDraw) -> Task:
        timing = PathTiming(LinePath(line.start, line.end.copy(), line.quat), line.speed)
        region = make_region(line.axes, line.caps, timing, shrink_to_goal=True, frame=line.rotation)
        return Task(timing, region, line.q0)
