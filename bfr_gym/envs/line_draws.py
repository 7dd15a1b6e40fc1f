"""RandomLine's task draws, compiled: a start configuration first, its TCP pose the path's start, then a goal.

Drawing the start configuration and taking the pose from forward kinematics costs one FK per candidate; the
goal then needs one inverse kinematics from two seeds. (``RandomLine-v1`` drew the line first and searched
for a start configuration by IK from 12 random seeds for each of about 14 candidate lines: 10-20 ms a reset.)
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.jit import jit
from bfr_gym.robot.chain import FK_P, FK_R, FK_SIZE, chain_into
from bfr_gym.robot.ik import IK_WORK_SIZE, solve_ik_into

FloatArray = NDArray[np.float64]


class LineLimits(NamedTuple):
    """What a drawn line must satisfy, as the compiled draws read it (lengths [m], angles [rad]).

    Attributes:
        start_low, start_range: Start configurations are ``start_low + start_range * u`` for uniform ``u`` (7,)
            [rad]: the joint range without a margin at each end.
        min_cos_tilt: Cosine of the largest angle between the tool axis (TCP z) and straight down.
        radius_range: Horizontal distance of both ends from the base axis (2,).
        height_range: Height of both ends (2,).
        sweep_range: Azimuth from the start to the goal about the base, either way (2,).
        min_length, max_length: Shortest and longest line.
        min_axis_clearance: Closest the line may pass to the base axis.
        shoulder: The shoulder's position (3,) and ``wrist_in_tcp`` the wrist centre in the TCP frame (3,).
        wrist_range: Shoulder-to-wrist distances the goal must lie within (2,) (the arm's reach).
        lower, upper: Joint limits (7,) [rad] the goal's configuration must lie strictly within.
    """

    start_low: FloatArray
    start_range: FloatArray
    min_cos_tilt: float
    radius_range: FloatArray
    height_range: FloatArray
    sweep_range: FloatArray
    min_length: float
    max_length: float
    min_axis_clearance: float
    shoulder: FloatArray
    wrist_in_tcp: FloatArray
    wrist_range: FloatArray
    lower: FloatArray
    upper: FloatArray


@jit
def first_start(u: FloatArray, begin: int, chain: FloatArray, limits: LineLimits, q: FloatArray) -> int:
    """The first row ``k >= begin`` of ``u`` (n, 7), uniform in [0, 1), whose start configuration (written to ``q``
    (7,) [rad]) puts the TCP within the radius and height ranges with the tool tilted no more than allowed;
    -1 if none. ``chain`` (8, 15) is the robot's compiled chain (:func:`bfr_gym.robot.chain.compiled_chain`)."""
    fk = np.empty(FK_SIZE)
    for k in range(begin, u.shape[0]):
        for i in range(7):
            q[i] = limits.start_low[i] + limits.start_range[i] * u[k, i]
        chain_into(q, chain, fk)
        if -fk[FK_R + 8] < limits.min_cos_tilt:  # the tool axis is R's last column; down is -z
            continue
        radius, height = math.hypot(fk[FK_P], fk[FK_P + 1]), fk[FK_P + 2]
        in_radius = limits.radius_range[0] <= radius <= limits.radius_range[1]
        if in_radius and limits.height_range[0] <= height <= limits.height_range[1]:
            return k
    return -1


@jit
def _nearest_distance(a: FloatArray, d: FloatArray, dims: int) -> float:
    """Distance from the origin to the nearest point of the segment ``a + t d``, ``t`` in [0, 1], in the first
    ``dims`` coordinates of ``a`` and ``d`` (3,) [m]."""
    along, length_sq = 0.0, 0.0
    for i in range(dims):
        along -= a[i] * d[i]
        length_sq += d[i] * d[i]
    t = min(max(along / max(length_sq, 1e-12), 0.0), 1.0)
    nearest = 0.0
    for i in range(dims):
        nearest += (a[i] + t * d[i]) ** 2
    return math.sqrt(nearest)


@jit
def _wrist_in_reach(start: FloatArray, goal: FloatArray, rotation: FloatArray, limits: LineLimits) -> bool:
    """Whether the wrist centre stays within the arm's reach of the shoulder all along the line from ``start`` to
    ``goal`` (3,) [m] at the fixed ``rotation`` (3, 3): the wrist then moves on a segment, whose farthest point
    from the shoulder is an end and whose nearest is found in closed form. Necessary for the line to be feasible
    without free axes (the elbow alone sets that distance on spherical-wrist arms)."""
    a, d = np.empty(3), np.empty(3)
    for i in range(3):
        offset = 0.0
        for j in range(3):
            offset += rotation[i, j] * limits.wrist_in_tcp[j]
        a[i] = start[i] + offset - limits.shoulder[i]
        d[i] = goal[i] - start[i]
    farthest = math.sqrt(
        max(a[0] ** 2 + a[1] ** 2 + a[2] ** 2, (a[0] + d[0]) ** 2 + (a[1] + d[1]) ** 2 + (a[2] + d[2]) ** 2)
    )
    return bool(limits.wrist_range[0] <= _nearest_distance(a, d, 3) and farthest <= limits.wrist_range[1])


@jit
def first_goal(
    u: FloatArray,
    start: FloatArray,
    rotation: FloatArray,
    quat: FloatArray,
    q0: FloatArray,
    chain: FloatArray,
    limits: LineLimits,
    max_iterations: int,
    goal: FloatArray,
) -> int:
    """The first row ``k`` of ``u`` (n, 4), uniform in [0, 1), whose goal (written to ``goal`` (3,) [m]) makes a
    valid line from ``start`` (3,) [m] and that the arm reaches with the start's orientation (``rotation`` (3, 3),
    ``quat`` (4,) w, x, y, z); -1 if none.

    Row ``k`` is the goal's radius, height, sweep and the sweep's sign (below 0.5: counter-clockwise). The goal is
    reached if the Newton IK converges within the joint limits from ``q0`` (7,) [rad] turned by the sweep about
    the base (when that keeps joint 1 within its limits) or from ``q0`` itself.
    """
    work, seed, q, delta = np.empty(IK_WORK_SIZE), np.empty(7), np.empty(7), np.empty(3)
    azimuth = math.atan2(start[1], start[0])
    for k in range(u.shape[0]):
        radius = limits.radius_range[0] + (limits.radius_range[1] - limits.radius_range[0]) * u[k, 0]
        height = limits.height_range[0] + (limits.height_range[1] - limits.height_range[0]) * u[k, 1]
        sweep = limits.sweep_range[0] + (limits.sweep_range[1] - limits.sweep_range[0]) * u[k, 2]
        if u[k, 3] >= 0.5:
            sweep = -sweep
        goal[0], goal[1], goal[2] = radius * math.cos(azimuth + sweep), radius * math.sin(azimuth + sweep), height
        length = math.sqrt((goal[0] - start[0]) ** 2 + (goal[1] - start[1]) ** 2 + (goal[2] - start[2]) ** 2)
        if not limits.min_length <= length <= limits.max_length:
            continue
        for i in range(3):
            delta[i] = goal[i] - start[i]
        if _nearest_distance(start, delta, 2) < limits.min_axis_clearance:  # horizontally, from the base axis
            continue
        if not _wrist_in_reach(start, goal, rotation, limits):
            continue
        seed[:] = q0
        seed[0] = q0[0] + sweep
        lower, upper = limits.lower, limits.upper
        turned = lower[0] < seed[0] < upper[0]
        if turned and solve_ik_into(chain, goal, quat, seed, lower, upper, 1e-10, max_iterations, work, q)[0]:
            return k
        if solve_ik_into(chain, goal, quat, q0, lower, upper, 1e-10, max_iterations, work, q)[0]:
            return k
    return -1
