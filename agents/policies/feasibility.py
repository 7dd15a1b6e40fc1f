"""Proofs that a task is infeasible for every policy: the elbow cannot bend enough for the wrist centre to come
as close to the shoulder as the path needs, whatever the bounds allow (the search planner's first check)."""

from __future__ import annotations

import itertools
import math
from typing import Any, Final

import gymnasium as gym
import numpy as np

from bfr_gym.control.rotations import matrix_from_quat
from bfr_gym.envs.base import BOUND_TOLERANCE, BoundedRedundancyEnv

_SIGNS: Final = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))  # box vertices (8, 3)


def wrist_reach_check(env: gym.Env[Any, Any], cells: int = 6) -> tuple[bool | None, str]:
    """Whether the current task is provably infeasible because the elbow cannot bend enough.

    On an arm whose wrist centre ``W = p - z d`` lies on the tool axis ``z`` and whose shoulder-to-wrist
    distance depends on the elbow alone (:attr:`bfr_gym.robot.reach.ArmReach.exact`: the LWR4+ and iiwa,
    with ``sqrt(0.4^2 + 0.39^2 + 2 0.4 0.39 cos q4)`` m on the LWR4+), that distance must stay within the
    elbow's reach (``|q4| < 120 deg``: above 0.3951 m on the LWR4+). Infeasible when, at some agent step of the path,
    :func:`wrist_distance_bounds` says no pose the bounds allow gets that far (or all are out of reach).
    Conservative: it never calls a feasible task infeasible (tests check it against solved tasks).

    Args:
        env: A ``bfr_gym`` env (or a wrapper of one) after ``reset``.
        cells: Cells per free rotation axis (more: tighter, slower).

    Returns:
        ``(False, why)`` when infeasible, else ``(None, why not proven)``.
    """
    base = env.unwrapped
    assert isinstance(base, BoundedRedundancyEnv) and base.task is not None, "a reset bfr_gym env"
    reach = base.reach
    if not (reach.exact and np.allclose(reach.wrist_in_tcp[:2], 0.0, atol=1e-12)):
        return None, f"not checked: the wrist of {base.arm.name!r} is not a centre on the tool axis"
    nearest, farthest = reach.elbow_reach
    closest = math.inf
    for k in range(int(base.task.timing.duration / base.agent_dt + 1e-9) + 1):  # states every episode has
        t = k * base.agent_dt
        far, near = wrist_distance_bounds(base, t, cells)
        closest = min(closest, far)
        if far < nearest:
            return False, (
                f"infeasible: at t = {t:.2f} s the wrist centre is at most {far:.5f} m from the shoulder, "
                f"q4 within its limits needs {nearest:.5f} m"
            )
        if near > farthest:
            return False, f"infeasible: at t = {t:.2f} s the wrist centre is at least {near:.4f} m from the shoulder"
    return None, f"not proven infeasible (the wrist centre can be {closest:.4f} m from the shoulder)"


def wrist_distance_bounds(env: BoundedRedundancyEnv, t: float, cells: int = 6) -> tuple[float, float]:
    """Upper and lower bound [m] on the wrist centre's distance from the shoulder over all poses allowed at
    time ``t`` [s]: free axes within their bounds, the others within the tracking tolerance, both plus
    twice the env's 1e-5.

    Upper: the position box's vertices (the largest distance over the tool axes is convex in the position),
    and per cell of the rotation box a cone around the cell centre's tool axis (``exp`` is 1-Lipschitz, so
    the axis stays within the cell's radius). Lower: the triangle inequality.
    """
    assert env.task is not None
    timing, region = env.task.timing, env.task.region
    offset, shoulder = -float(env.reach.wrist_in_tcp[2]), env.reach.shoulder  # wrist centre to TCP [m]
    s, p_d, quat_d, _ = timing.target(t)
    z_d, frame = matrix_from_quat(quat_d)[:, 2], region.frame(s)
    half = np.asarray(env.tracking_tolerance, dtype=float) + 2.0 * BOUND_TOLERANCE  # largest |deviation|
    lower, upper = region.bounds(s, t)
    half[region.indices] = np.maximum(-lower, upper) + 2.0 * BOUND_TOLERANCE
    free_rot = region.mask[3:]
    axes = [(np.arange(cells) + 0.5) / cells * 2.0 - 1.0 if free else np.zeros(1) for free in free_rot]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3) * half[3:]
    radius = float(np.linalg.norm(np.where(free_rot, half[3:] / cells, half[3:])))
    rotvec = centres @ frame.T  # world rotation vectors of the cell centres (m, 3)
    turn = np.linalg.norm(rotvec, axis=1, keepdims=True)
    unit = rotvec / np.maximum(turn, 1e-300)  # Rodrigues: the tool axis at the cell centres (m, 3)
    axis = z_d * np.cos(turn) + np.cross(unit, z_d) * np.sin(turn) + unit * (unit @ z_d)[:, None] * (1 - np.cos(turn))
    wrist = p_d - shoulder + (_SIGNS * half[:3]) @ frame.T  # W + offset z, per position vertex (8, 3)
    norm = np.linalg.norm(wrist, axis=1, keepdims=True)
    angle = np.arccos(np.clip(wrist @ axis.T / norm, -1.0, 1.0))  # between wrist and axis (8, m)
    widest = np.maximum(math.pi - angle - radius, 0.0)  # smallest angle between W + offset z and -z
    far = float(np.sqrt(norm**2 + offset**2 + 2.0 * offset * norm * np.cos(widest)).max())
    tilt = offset * min(float(np.linalg.norm(half[3:])), math.pi)  # |offset (z - z_d)| at most
    near = float(np.linalg.norm(p_d - offset * z_d - shoulder) - np.linalg.norm(half[:3])) - tilt
    return far, near
