"""Unit quaternions in (w, x, y, z) order and rotation matrices: numpy helpers and the compiled kernels' versions."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.jit import jit

FloatArray = NDArray[np.float64]


def quat_multiply(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product ``a b`` of quaternions (w, x, y, z), shape (..., 4) each (batches broadcast)."""
    aw, ax, ay, az = (a[..., i] for i in range(4))
    bw, bx, by, bz = (b[..., i] for i in range(4))
    product = np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )
    result: FloatArray = np.moveaxis(product, 0, -1)
    return result


def quat_conjugate(q: FloatArray) -> FloatArray:
    """Conjugate (the inverse, for a unit quaternion), shape (4,)."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_log(q: FloatArray) -> FloatArray:
    """Logarithm of a unit quaternion: the vector part ``(theta / 2) * axis``, shape (3,).

    The sign of ``q`` is chosen so that ``w >= 0``: the result is the shortest rotation, ``theta <= pi``.
    """
    if q[0] < 0.0:
        q = -q
    vector = q[1:]
    sin_half = float(np.linalg.norm(vector))
    if sin_half < 1e-12:
        return np.asarray(vector, dtype=np.float64).copy()  # log -> v to first order; exact at zero
    half_angle = np.arctan2(sin_half, q[0])
    return np.asarray(vector * (half_angle / sin_half), dtype=np.float64)


def quat_exp(rotation_vectors: FloatArray) -> FloatArray:
    """Unit quaternions (n, 4) of rotation vectors (n, 3) [rad] (axis times angle)."""
    angle = np.linalg.norm(rotation_vectors, axis=-1, keepdims=True)
    small = angle < 1e-12
    safe = np.where(small, 1.0, angle)
    vector = np.where(small, 0.5 * rotation_vectors, np.sin(0.5 * safe) * rotation_vectors / safe)
    quats = np.concatenate([np.cos(0.5 * angle), vector], axis=-1)
    result: FloatArray = quats / np.linalg.norm(quats, axis=-1, keepdims=True)
    return result


def quat_from_matrix(rotation: FloatArray) -> FloatArray:
    """Unit quaternion (w, x, y, z) with ``w >= 0`` of a rotation matrix, shape (3, 3) -> (4,)."""
    m = rotation
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        r = np.sqrt(1.0 + trace) * 2.0
        q = np.array([0.25 * r, (m[2, 1] - m[1, 2]) / r, (m[0, 2] - m[2, 0]) / r, (m[1, 0] - m[0, 1]) / r])
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        r = np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2.0
        q = np.array([(m[2, 1] - m[1, 2]) / r, 0.25 * r, (m[0, 1] + m[1, 0]) / r, (m[0, 2] + m[2, 0]) / r])
    elif m[1, 1] > m[2, 2]:
        r = np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2.0
        q = np.array([(m[0, 2] - m[2, 0]) / r, (m[0, 1] + m[1, 0]) / r, 0.25 * r, (m[1, 2] + m[2, 1]) / r])
    else:
        r = np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2.0
        q = np.array([(m[1, 0] - m[0, 1]) / r, (m[0, 2] + m[2, 0]) / r, (m[1, 2] + m[2, 1]) / r, 0.25 * r])
    q /= np.linalg.norm(q)
    return q if q[0] >= 0.0 else -q


def matrix_from_quat(q: FloatArray) -> FloatArray:
    """Rotation matrix of a unit quaternion (w, x, y, z), shape (..., 4) -> (..., 3, 3)."""
    w, x, y, z = (q[..., i] for i in range(4))
    matrix = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    result: FloatArray = np.moveaxis(matrix, (0, 1), (-2, -1))  # the batch axes first
    return result


@jit
def axis_angle_matrix(axis: FloatArray, angle: float) -> FloatArray:
    """Rotation by ``angle`` [rad] about the unit ``axis`` (3,), shape (3, 3) (Rodrigues); compiled, so that
    kernels call it too."""
    skew = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    result: FloatArray = np.eye(3) + np.sin(angle) * skew + (1.0 - np.cos(angle)) * skew @ skew
    return result


def rotation_about(axis: str, angle: float) -> FloatArray:
    """Elementary rotation ``R_axis(angle)`` for axis ``"x"``, ``"y"`` or ``"z"`` [rad], shape (3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    if axis == "x":
        return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])
    if axis == "z":
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    raise ValueError(f"unknown axis {axis!r}; accepted are 'x', 'y', 'z'")


@jit
def quat_into(m: FloatArray, q: FloatArray) -> None:
    """Unit quaternion (w, x, y, z), w >= 0, of the rotation ``m`` (9,) row-major, into ``q`` (4,)."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8]
    trace = m00 + m11 + m22
    if trace > 0.0:
        r = np.sqrt(1.0 + trace) * 2.0
        q[0], q[1], q[2], q[3] = 0.25 * r, (m21 - m12) / r, (m02 - m20) / r, (m10 - m01) / r
    elif m00 > m11 and m00 > m22:
        r = np.sqrt(1.0 + m00 - m11 - m22) * 2.0
        q[0], q[1], q[2], q[3] = (m21 - m12) / r, 0.25 * r, (m01 + m10) / r, (m02 + m20) / r
    elif m11 > m22:
        r = np.sqrt(1.0 + m11 - m00 - m22) * 2.0
        q[0], q[1], q[2], q[3] = (m02 - m20) / r, (m01 + m10) / r, 0.25 * r, (m12 + m21) / r
    else:
        r = np.sqrt(1.0 + m22 - m00 - m11) * 2.0
        q[0], q[1], q[2], q[3] = (m10 - m01) / r, (m02 + m20) / r, (m12 + m21) / r, 0.25 * r
    norm = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sign = -1.0 if q[0] / norm < 0.0 else 1.0
    for i in range(4):
        q[i] = sign * (q[i] / norm)


@jit
def quat_rotate(q: FloatArray, x: float, y: float, z: float) -> tuple[float, float, float]:
    """The vector ``(x, y, z)`` turned by the unit quaternion ``q`` (4,) (w, x, y, z):
    ``v + w t + u x t`` with ``t = 2 u x v``."""
    w, u0, u1, u2 = q[0], q[1], q[2], q[3]
    t0, t1, t2 = 2.0 * (u1 * z - u2 * y), 2.0 * (u2 * x - u0 * z), 2.0 * (u0 * y - u1 * x)
    return x + w * t0 + u1 * t2 - u2 * t1, y + w * t1 + u2 * t0 - u0 * t2, z + w * t2 + u0 * t1 - u1 * t0


@jit
def rotation_error_into(quat_d: FloatArray, quat: FloatArray, out: FloatArray) -> None:
    """``2 log(Q_d Q^-1)`` [rad] of unit quaternions (4,) into ``out`` (3,): the rotation vector of ``R_d R^T``,
    angle ``<= pi`` (the orientation part of eq. 7)."""
    aw, ax, ay, az = quat_d[0], quat_d[1], quat_d[2], quat_d[3]
    bw, bx, by, bz = quat[0], -quat[1], -quat[2], -quat[3]
    w = aw * bw - ax * bx - ay * by - az * bz
    v0 = aw * bx + ax * bw + ay * bz - az * by
    v1 = aw * by - ax * bz + ay * bw + az * bx
    v2 = aw * bz + ax * by - ay * bx + az * bw
    if w < 0.0:
        w, v0, v1, v2 = -w, -v0, -v1, -v2
    sin_half = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    factor = 2.0 if sin_half < 1e-12 else 2.0 * np.arctan2(sin_half, w) / sin_half
    out[0], out[1], out[2] = factor * v0, factor * v1, factor * v2
