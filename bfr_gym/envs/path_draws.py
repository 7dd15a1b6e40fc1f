"""RandomPath's path draws, compiled: candidate paths from a start configuration, drawn and tested in one call.

A path is drawn from a start configuration (from :func:`bfr_gym.envs.line_draws.first_start`): its points and two
key orientations. About five in six fail a test, so drawing and testing them before building the path, its
orientation profile and timing (Python objects, a few hundred microseconds) keeps a reset within a couple of
milliseconds. The geometry is :mod:`bfr_gym.core.curve_math`'s, the same as the path classes'.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.curve_math import (
    ARC_FRAME_SIZE,
    arc_frame_into,
    arc_into,
    profile_into,
    profile_steps_into,
    spline_into,
    spline_length,
    spline_set_up,
)
from bfr_gym.core.jit import jit
from bfr_gym.core.rotations import axis_angle_matrix, quat_into, quat_rotate
from bfr_gym.envs.line_draws import LineLimits
from bfr_gym.robot.ik import IK_WORK_SIZE, solve_ik_into

FloatArray = NDArray[np.float64]

#: Points along the path whose wrist centre must be within reach (a necessary test before any IK).
REACH_SAMPLES: Final = 17
#: Lowest the path may pass [m].
MIN_HEIGHT: Final = 0.1
#: Points of each kind of path: a line, a circular arc through a via point, a spline through two.
POINTS_PER_KIND: Final = (2, 3, 4)
ARC_POINTS: Final = 3
#: Columns of a row of draws (:func:`first_path`): the kind, three (radius, height) pairs, the sweep, its sign and
#: the turn.
PATH_DRAW_SIZE: Final = 10
SWEEP: Final = 7


@jit
def _wrist_in_reach(position: FloatArray, quat: FloatArray, limits: LineLimits) -> bool:
    """Whether the wrist centre is within the arm's reach of the shoulder with the TCP at ``position`` (3,) [m]
    turned by ``quat`` (4,)."""
    offset = limits.wrist_in_tcp
    r0, r1, r2 = quat_rotate(quat, offset[0], offset[1], offset[2])
    d0 = position[0] + r0 - limits.shoulder[0]
    d1 = position[1] + r1 - limits.shoulder[1]
    d2 = position[2] + r2 - limits.shoulder[2]
    distance = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    return bool(limits.wrist_range[0] <= distance <= limits.wrist_range[1])


@jit
def _draw_path(
    u: FloatArray,
    turn_axis: FloatArray,
    start: FloatArray,
    first: FloatArray,
    max_turn: float,
    limits: LineLimits,
    points: FloatArray,
    keys: FloatArray,
) -> float:
    """One path of :func:`first_path` into ``points`` (m, 3) [m] and ``keys`` (2, 4); returns its sweep [rad]."""
    later = points.shape[0] - 1
    sweep_low, sweep_high = limits.sweep_range[0], limits.sweep_range[1]
    sweep: float = sweep_low + (sweep_high - sweep_low) * u[SWEEP]
    if u[SWEEP + 1] >= 0.5:
        sweep = -sweep
    azimuth = math.atan2(start[1], start[0])
    points[0] = start
    for j in range(later):
        r_low, r_high = limits.radius_range[0], limits.radius_range[1]
        h_low, h_high = limits.height_range[0], limits.height_range[1]
        radius, height = r_low + (r_high - r_low) * u[1 + 2 * j], h_low + (h_high - h_low) * u[2 + 2 * j]
        angle = azimuth + (j + 1) / later * sweep
        points[j + 1, 0], points[j + 1, 1] = radius * math.cos(angle), radius * math.sin(angle)
        points[j + 1, 2] = height
    # The end orientation: the start's turned by the angle about the axis, in world axes (Rodrigues).
    last = axis_angle_matrix(turn_axis / math.sqrt(turn_axis @ turn_axis), max_turn * u[SWEEP + 2]) @ first
    quat_into(np.ascontiguousarray(first).reshape(9), keys[0])
    quat_into(last.reshape(9), keys[1])
    return sweep


@jit
def first_path(
    u: FloatArray,
    turn_axes: FloatArray,
    start: FloatArray,
    first: FloatArray,
    q0: FloatArray,
    max_turn: float,
    chain: FloatArray,
    limits: LineLimits,
    max_iterations: int,
    points: FloatArray,
    keys: FloatArray,
) -> tuple[int, int]:
    """The first of the paths drawn by the rows of ``u`` (n, :data:`PATH_DRAW_SIZE`), uniform in [0, 1), and
    ``turn_axes`` (n, 3), normally distributed, that passes :func:`path_passes`: ``(row, number of points)``, its
    points written to ``points[:number]`` ((4, 3) [m]) and its key orientations to ``keys`` (2, 4); ``(-1, 0)`` if
    none does. Each path starts at the TCP pose ``start`` (3,) [m], ``first`` (3, 3) of the start configuration
    ``q0`` (7,) [rad].

    Row layout: the kind (:data:`POINTS_PER_KIND`, equally likely); each later point's radius and height within
    ``limits.radius_range`` and ``limits.height_range``, at even fractions of the sweep about the base; the sweep
    within ``limits.sweep_range`` and its sign (below 0.5: counter-clockwise); the tool's turn from start to end,
    up to ``max_turn`` [rad] about the row's turn axis.
    """
    for k in range(u.shape[0]):
        count = POINTS_PER_KIND[min(int(len(POINTS_PER_KIND) * u[k, 0]), len(POINTS_PER_KIND) - 1)]
        path = points[:count]
        sweep = _draw_path(u[k], turn_axes[k], start, first, max_turn, limits, path, keys)
        if path_passes(path, count == ARC_POINTS, keys, q0, sweep, chain, limits, max_iterations):
            return k, count
    return -1, 0


@jit
def path_passes(
    points: FloatArray,
    is_arc: bool,
    keys: FloatArray,
    q0: FloatArray,
    sweep: float,
    chain: FloatArray,
    limits: LineLimits,
    max_iterations: int,
) -> bool:
    """Whether the path through ``points`` (m, 3) [m] (a circular arc through three if ``is_arc``, else a natural
    spline), turning smoothly from ``keys[0]`` to ``keys[1]`` (2, 4) (w, x, y, z), passes RandomPath's tests.

    It must be a proper curve of ``limits.min_length`` to ``limits.max_length`` [m]; at
    :data:`REACH_SAMPLES` even ``s`` it must stay ``limits.min_axis_clearance`` from the base axis and
    :data:`MIN_HEIGHT` above the floor with the wrist centre within ``limits.wrist_range`` of the shoulder; and
    the Newton IK (``chain`` (8, 15), at most ``max_iterations``) must reach its end pose within the joint limits
    from the start configuration ``q0`` (7,) [rad] turned by ``sweep`` [rad] about the base (when joint 1 stays
    within its limits) or from ``q0`` itself.
    """
    s = np.linspace(0.0, 1.0, REACH_SAMPLES)
    positions, tangents = np.empty((REACH_SAMPLES, 3)), np.empty((REACH_SAMPLES, 3))
    if is_arc:
        frame = np.empty(ARC_FRAME_SIZE)
        if arc_frame_into(points[0], points[1], points[2], frame) != 0:
            return False
        length = frame[9] * frame[10]
        if not limits.min_length <= length <= limits.max_length:
            return False
        arc_into(frame, s, positions, tangents)
    else:
        knots, second = np.empty(points.shape[0]), np.empty(points.shape)
        if not spline_set_up(points, knots, second):
            return False
        if not limits.min_length <= spline_length(knots, points, second) <= limits.max_length:
            return False
        spline_into(knots, points, second, s, positions, tangents)
    for n in range(REACH_SAMPLES):
        if math.hypot(positions[n, 0], positions[n, 1]) < limits.min_axis_clearance or positions[n, 2] < MIN_HEIGHT:
            return False
    steps, quats, rates = np.empty((1, 3)), np.empty((REACH_SAMPLES, 4)), np.empty((REACH_SAMPLES, 3))
    profile_steps_into(keys, steps)
    profile_into(keys, np.array([0.0, 1.0]), steps, True, s, quats, rates)
    for n in range(REACH_SAMPLES):
        if not _wrist_in_reach(positions[n], quats[n], limits):
            return False
    work, q = np.empty(IK_WORK_SIZE), np.empty(7)
    goal, quat = points[points.shape[0] - 1].copy(), keys[1].copy()
    seed = q0.copy()
    seed[0] += sweep
    lower, upper = limits.lower, limits.upper
    turned = lower[0] < seed[0] < upper[0]
    if turned and solve_ik_into(chain, goal, quat, seed, lower, upper, 1e-10, max_iterations, work, q)[0]:
        return True
    return bool(solve_ik_into(chain, goal, quat, q0, lower, upper, 1e-10, max_iterations, work, q)[0])
