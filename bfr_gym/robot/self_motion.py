"""Self-motion: moving the joints along the TCP Jacobian's null vector, which leaves the TCP pose where it is.

For a 7-joint arm on a 6-D pose task the null space of the TCP Jacobian ``J`` (6, 7) is one-dimensional away from
singularities: its unit vector ``n`` (``J n = 0``) is the last right singular vector of ``J``. Walking along it
swings the elbow about the shoulder-wrist line without moving the tool ("swivel").
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.jit import jit
from bfr_gym.robot.chain import forward_kinematics, tcp_jacobian

FloatArray = NDArray[np.float64]


@jit
def null_vector(q: FloatArray, chain: FloatArray) -> FloatArray:
    """Unit null vector (7,) of the TCP Jacobian at ``q`` [rad] (7,), signed so that its joint-3 entry is >= 0
    (any fixed convention: the walk below keeps a continuous sign from there)."""
    p, _, joints, axes = forward_kinematics(q, chain)
    n: FloatArray = np.linalg.svd(tcp_jacobian(p, joints, axes))[2][-1].copy()
    if n[2] < 0.0:
        n = -n
    return n


@jit
def walk_self_motion(q: FloatArray, chain: FloatArray, step: float, count: int) -> FloatArray:
    """The configurations [rad] (count + 1, 7) after 0, 1, ..., ``count`` steps of ``step`` [rad, joint-space arc
    length; its sign picks the direction, :func:`null_vector`'s at ``q`` for ``step > 0``] from ``q`` (7,) along
    the null vector, whose sign is kept continuous from step to step. First order: the TCP pose drifts by about
    the square of the step per step, so callers that need the pose exactly correct it by inverse kinematics
    (:func:`bfr_gym.robot.ik.follow_poses_kernel` does, from its first pose on). Joint limits are not applied."""
    out = np.empty((count + 1, 7))
    out[0] = q
    previous = null_vector(q, chain)
    for k in range(count):
        n = null_vector(out[k], chain)
        if np.dot(n, previous) < 0.0:
            n = -n
        out[k + 1] = out[k] + step * n
        previous = n
    return out
