"""``bfr_gym/RandomLine-v1``: a new straight-line task every episode."""

from __future__ import annotations

import math
from typing import Any, Final

import mujoco
import numpy as np
from numpy.typing import NDArray

from bfr_gym.control.region import AXIS_NAMES
from bfr_gym.core.rotations import axis_angle_matrix, quat_from_matrix, rotation_about
from bfr_gym.envs.base import BoundedRedundancyEnv
from bfr_gym.envs.observation import joint_margins
from bfr_gym.envs.task import Task, make_region
from bfr_gym.errors import ConfigurationError
from bfr_gym.paths import LinePath, PathTiming
from bfr_gym.robot.ik import CompiledIK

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
SPEED_RANGE: Final = (0.08, 0.16)  # [m/s]
#: Closest the line may pass to the base axis [m].
MIN_AXIS_CLEARANCE: Final = 0.2
IK_SEEDS: Final = 12
#: Start configurations closer than this (max abs joint difference) count as the same branch [rad].
DISTINCT_BRANCH: Final = 0.2
MIN_START_MARGIN: Final = 0.05
MAX_ATTEMPTS: Final = 2000  # about 4 % of draws are accepted: 2000 failures in a row is ~1e-37


def _segment_axis_distance(start: FloatArray, end: FloatArray) -> float:
    """Closest horizontal distance of the segment to the vertical axis through the base [m]."""
    a, b = start[:2], end[:2]
    delta = b - a
    t = float(np.clip(-a @ delta / max(float(delta @ delta), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(a + t * delta))


_SIGNS: Final = (-1.0, 1.0)
#: How far inside a rejection threshold the quick pre-check must find a draw to reject it [m]: far more than
#: the rounding by which its arithmetic differs from the exact test's, so both reject the same draws.
_QUICK_MARGIN: Final = 1e-9


def _scaled(u: Any, low: Any, high: Any) -> Any:
    """``rng.uniform(low, high)`` from ``u = rng.random()``: numpy's own expression, so the same bits."""
    return low + (high - low) * u


def _tool_to_world(tilt_direction: float, tilt: float, spin: float, w: list[float]) -> tuple[float, float, float]:
    """``R w`` for the tool rotation ``R = R_tilt R_y(pi) R_z(spin)`` of :meth:`RandomLineEnv._line` (``R_tilt`` by
    Rodrigues' formula about ``(cos d, sin d, 0)``), in floats."""
    w0, w1, w2 = w
    v0, v1, v2 = math.cos(spin) * w0 - math.sin(spin) * w1, math.sin(spin) * w0 + math.cos(spin) * w1, w2
    v0, v2 = math.cos(math.pi) * v0 + math.sin(math.pi) * v2, -math.sin(math.pi) * v0 + math.cos(math.pi) * v2
    kx, ky = math.cos(tilt_direction), math.sin(tilt_direction)
    c, s, along = math.cos(tilt), math.sin(tilt), (kx * v0 + ky * v1) * (1.0 - math.cos(tilt))
    return v0 * c + ky * v2 * s + kx * along, v1 * c - kx * v2 * s + ky * along, v2 * c + (kx * v1 - ky * v0) * s


def _clearly_infeasible(
    u: FloatArray, sign: float, wrist_in_tcp: FloatArray, shoulder: FloatArray, reach: tuple[float, float]
) -> bool:
    """Whether the line drawn from ``u`` (9,) and ``sign`` fails a test of :meth:`RandomLineEnv._line` by more than
    :data:`_QUICK_MARGIN`: too short, too close to the base axis, or an end's wrist centre (``wrist_in_tcp`` (3,)
    [m] in the tool frame) farther from ``shoulder`` (3,) [m] than ``reach`` allows; in plain float arithmetic (a
    few microseconds; the exact tests build arrays for tens). Draws near a threshold pass on to the exact tests, so
    the accepted tasks are the exact tests' own."""
    values = u.tolist()
    azimuth, tilt_direction, spin = (_scaled(v, -math.pi, math.pi) for v in values[:3])
    tilt = _scaled(values[3], 0.0, MAX_TILT)
    sweep = _scaled(values[8], *SWEEP_RANGE) * sign
    points = []
    for r, a, z in (
        (_scaled(values[4], *RADIUS_RANGE), azimuth, _scaled(values[6], *HEIGHT_RANGE)),
        (_scaled(values[5], *RADIUS_RANGE), azimuth + sweep, _scaled(values[7], *HEIGHT_RANGE)),
    ):
        points.append((r * math.cos(a), r * math.sin(a), z))
    (x0, y0, z0), (x1, y1, z1) = points
    dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
    if math.sqrt(dx * dx + dy * dy + dz * dz) < MIN_LENGTH - _QUICK_MARGIN:
        return True
    t = min(max(-(x0 * dx + y0 * dy) / max(dx * dx + dy * dy, 1e-12), 0.0), 1.0)
    if math.hypot(x0 + t * dx, y0 + t * dy) < MIN_AXIS_CLEARANCE - _QUICK_MARGIN:
        return True
    offset = _tool_to_world(tilt_direction, tilt, spin, wrist_in_tcp.tolist())
    sx, sy, sz = shoulder.tolist()
    for x, y, z in points:
        wx, wy, wz = x + offset[0] - sx, y + offset[1] - sy, z + offset[2] - sz
        distance = math.sqrt(wx * wx + wy * wy + wz * wz)
        if distance < reach[0] - _QUICK_MARGIN or distance > reach[1] + _QUICK_MARGIN:
            return True
    return False


class RandomLineEnv(BoundedRedundancyEnv):
    """Follow a random straight line with a random tool orientation and a random free region.

    ## Description
    As :class:`bfr_gym.envs.line_tracking.LineTrackingEnv`, but each ``reset`` draws a task from the
    env's ``np_random``:

    * Tool orientation: pointing down, tilted by up to 45 deg towards a uniform azimuth, spun uniformly
      about its own axis. The task frame is this tool frame: ``x, y, z`` are the tool's axes (``z`` along
      the tool), ``rx, ry`` tilt it, ``rz`` spins it.
    * P1 and P2: horizontal distances 0.3-0.7 m from the base axis and heights 0.2-0.7 m, each uniform;
      P1 at a uniform azimuth, P2 40-150 deg further round the base, either way (the paper's line sweeps
      about 127 deg). Rejected: lines shorter than 0.3 m, passing closer than 0.2 m to the base axis, or
      with an end whose wrist centre is out of the arm's reach (rejection sampling).
    * Speed 0.08-0.16 m/s.
    * Free axes: each of x, y, z, rx, ry, rz independently with probability 0.4, 0.4, 0.2, 0.4, 0.4, 0.6
      (so about 5 % of tasks have none). Symmetric caps uniform in 0.01-0.1 m and 0.05-0.6 rad, shrinking
      to zero at the goal as ``min(2 ||p(s) - p(1)||, cap)``.
    * Start configuration: inverse kinematics at P1 from 12 uniform seeds; one of the distinct solutions
      (different null-space branches) within the limits, collision-free and with every joint margin
      above 0.05, chosen uniformly. The goal pose must be reachable too.

    Whether the task can be finished is not checked: some need the free region, some defeat the eq. 13
    baseline; that is the headroom for learning.

    ## Action Space
    As ``LineTracking-v1``: ``Box(-1, 1, (7,), float32)``, ``qdot_n = clip(action, -1, 1) * null_space_speed``.

    ## Observation Space
    As ``LineTracking-v1``: ``Box(-1, 1, (62,), float32)`` (table in :mod:`bfr_gym.envs.observation`);
    deviations and bounds are in the tool frame described above.

    ## Rewards
    As ``LineTracking-v1`` (:class:`bfr_gym.envs.reward.RewardWeights`).

    ## Episode End
    As ``LineTracking-v1``; ``max_episode_steps`` is 300 at 25 Hz (the longest path lasts 11.25 s).

    ## Starting State
    Drawn as above; the same seed gives the same task.

    ## Arguments
    ``robot``, ``tool_length`` [m], ``kp``, ``self_motion_limit``, ``tracking_tolerance``, ``null_space_speed``,
    ``plant``, ``control_rate``, ``action_rate``, ``reward_weights``, ``render_mode``, ``render_size``, as for
    ``LineTracking-v1``.

    ## Version History
    * v1: non-free axes held within ``tracking_tolerance`` (1 mm / 1 mrad by default) by the exact check of
      the next pose, reported as ``info["tracking_error"]`` and counted in ``cost``; the dynamic plant's
      joints never exceed their velocity or position limits; every info key has one type in every step
      (``joint_limit_reached`` is -1 for none, ``is_success`` is in every step's info); ``step()`` after
      termination raises ``ResetNeeded``; kwargs, actions and ``reset`` options are checked strictly.
    * v0: initial release.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._probe_data = mujoco.MjData(self.model)
        self._ik = CompiledIK(self.kinematics)

    def _make_task(self) -> Task:
        rng = self.np_random
        for _ in range(MAX_ATTEMPTS):
            task = self._draw(rng)
            if task is not None:
                return task
        raise ConfigurationError(f"no feasible random task found in {MAX_ATTEMPTS} draws")

    def _draw(self, rng: np.random.Generator) -> Task | None:
        # The line's nine uniform numbers and the sweep's sign, drawn as ``rng.uniform(-pi, pi, size=3)``,
        # ``uniform(0, MAX_TILT)``, ``uniform(*RADIUS_RANGE, size=2)``, ``uniform(*HEIGHT_RANGE, size=2)``,
        # ``uniform(*SWEEP_RANGE)`` and ``choice([-1.0, 1.0])`` would draw them (each uniform is
        # ``low + (high - low) * random()``, the choice is ``integers(2)``): the same numbers in two calls.
        u = rng.random(9)
        sign = _SIGNS[int(rng.integers(2))]
        if _clearly_infeasible(u, sign, self.reach.wrist_in_tcp, self.reach.shoulder, self.reach.wrist_range):
            return None  # about two draws in five end here, before any array is made
        line = self._line(u, sign)
        if line is None:
            return None
        rotation, start, end = line
        # The speed, the free axes, their caps and the IK seeds, drawn as ``uniform(*SPEED_RANGE)``,
        # ``uniform(size=6)``, one ``uniform(*range)`` per free axis and ``uniform(lower, upper, (IK_SEEDS, 7))``
        # would draw them, in two calls; the objects of the task are made once it is accepted.
        v = rng.random(7)
        speed = float(_scaled(v[0], *SPEED_RANGE))
        free = v[1:] < np.array(FREE_PROBABILITY)
        axes = tuple(name for name, is_free in zip(AXIS_NAMES, free, strict=True) if is_free)
        w = rng.random(len(axes) + IK_SEEDS * 7)
        caps = np.array(
            [
                _scaled(w[j], *(POSITION_CAP_RANGE if a in ("x", "y", "z") else ROTATION_CAP_RANGE))
                for j, a in enumerate(axes)
            ]
        )
        seeds = _scaled(w[len(axes) :].reshape(IK_SEEDS, 7), self.lower_limits, self.upper_limits)
        quat = quat_from_matrix(rotation)
        starts = self._start_configurations(seeds, start, quat)
        if not starts:
            return None
        q0 = starts[int(rng.integers(len(starts)))]
        if not self._ik.reachable_from_any(end, quat, np.array([q0, *starts]), max_iterations=60):
            return None
        timing = PathTiming(LinePath(start, end, quat), speed)
        return Task(timing, make_region(axes, caps, timing, shrink_to_goal=True, frame=rotation), q0)

    def _line(self, u: FloatArray, sign: float) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """The tool rotation, P1 and P2 drawn as ``u`` (9,) and ``sign`` say, or None where the line is rejected:
        shorter than MIN_LENGTH, closer than MIN_AXIS_CLEARANCE to the base axis, or an end's wrist out of reach."""
        (azimuth, tilt_direction, spin), tilt = _scaled(u[:3], -np.pi, np.pi), _scaled(u[3], 0.0, MAX_TILT)
        tilt_axis = np.array([np.cos(tilt_direction), np.sin(tilt_direction), 0.0])
        rotation = axis_angle_matrix(tilt_axis, tilt) @ rotation_about("y", np.pi) @ rotation_about("z", spin)

        radii, heights = _scaled(u[4:6], *RADIUS_RANGE), _scaled(u[6:8], *HEIGHT_RANGE)
        sweep = _scaled(u[8], *SWEEP_RANGE) * sign
        angles = np.array([azimuth, azimuth + sweep])
        start, end = (
            np.array([r * np.cos(a), r * np.sin(a), z]) for r, a, z in zip(radii, angles, heights, strict=True)
        )
        if np.linalg.norm(end - start) < MIN_LENGTH or _segment_axis_distance(start, end) < MIN_AXIS_CLEARANCE:
            return None
        if not all(self.reach.wrist_reachable(point, rotation) for point in (start, end)):
            return None
        return rotation, start, end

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
            self._probe_data.qpos[:] = q
            mujoco.mj_kinematics(self.model, self._probe_data)
            mujoco.mj_collision(self.model, self._probe_data)
            if self._probe_data.ncon == 0:
                found.append(q)
        return found
