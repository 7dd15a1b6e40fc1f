"""Compiled (numba) twin of :meth:`BoundedRedundancyController.compute` for the built-in tasks.

The reference in ``controller.py`` is the specification; this module computes the same command
(tested to 1e-12) without Python overhead, for tasks made of a :class:`~bfr_gym.paths.LinePath`,
:class:`~bfr_gym.control.region.ConstantBounds` or :class:`~bfr_gym.control.region.GoalShrinkingBounds`
and a constant task frame. Differences in *how*, not *what*:

* forward kinematics and the TCP Jacobian from the parameter table (the same chain pinocchio builds
  from the generated MJCF; tested to 1e-12 against it);
* ``J^#`` from a Householder QR of ``J^T`` instead of an SVD (the same matrix, as accurate); the smallest
  singular value, needed only to decide on damping, is bounded below by ``1 / ||R^-1||_F`` and computed
  exactly (Jacobi eigenvalues) only when that bound falls under the threshold; with damping,
  ``J^T (J J^T + lambda^2 I)^-1`` as the QR pseudo-inverse of ``[J, lambda I]``;
* small loops instead of BLAS (numba's matrix product would need SciPy, and these are 6 x 7).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np
from numpy.typing import NDArray

from bfr_gym.control.linalg import MAX_DAMPING, SINGULAR_VALUE_THRESHOLD
from bfr_gym.control.safety import CHECK_SLACK, NEWTON_CORRECTIONS, SCALE_BISECTION_STEPS
from bfr_gym.robot.lwr4 import LWR4_JOINTS

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
_Function = TypeVar("_Function", bound=Callable[..., Any])


def _jit(function: _Function) -> _Function:
    """Compile with numba (cached on disk next to this file); keeps the signature for type checkers."""
    return cast(_Function, numba.njit(cache=True, error_model="numpy")(function))


@_jit
def _mm(a: FloatArray, b: FloatArray) -> FloatArray:
    """Matrix product by loops: numba's ``@`` needs SciPy's BLAS, and these matrices are tiny."""
    n, k, m = a.shape[0], a.shape[1], b.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for r in range(k):
                acc += a[i, r] * b[r, j]
            out[i, j] = acc
    return out


@_jit
def _mv(a: FloatArray, x: FloatArray) -> FloatArray:
    n, k = a.shape
    out = np.zeros(n)
    for i in range(n):
        acc = 0.0
        for r in range(k):
            acc += a[i, r] * x[r]
        out[i] = acc
    return out


@_jit
def _dot(x: FloatArray, y: FloatArray) -> float:
    acc = 0.0
    for i in range(x.shape[0]):
        acc += x[i] * y[i]
    return acc


@_jit
def _smallest_eigenvalue(a: FloatArray) -> float:
    """Smallest eigenvalue of a symmetric matrix by cyclic Jacobi rotations (numba has no LAPACK here)."""
    m = a.copy()
    n = m.shape[0]
    for _ in range(100):
        off = 0.0
        for i in range(n):
            for j in range(i + 1, n):
                off += m[i, j] * m[i, j]
        if off < 1e-30 * max(1.0, np.trace(m) ** 2):
            break
        for p in range(n):
            for r in range(p + 1, n):
                if m[p, r] == 0.0:
                    continue
                theta = (m[r, r] - m[p, p]) / (2.0 * m[p, r])
                t = np.sign(theta) / (abs(theta) + np.sqrt(theta * theta + 1.0)) if theta != 0.0 else 1.0
                c = 1.0 / np.sqrt(t * t + 1.0)
                sn = t * c
                for k in range(n):
                    mkp, mkr = m[k, p], m[k, r]
                    m[k, p], m[k, r] = c * mkp - sn * mkr, sn * mkp + c * mkr
                for k in range(n):
                    mpk, mrk = m[p, k], m[r, k]
                    m[p, k], m[r, k] = c * mpk - sn * mrk, sn * mpk + c * mrk
    smallest: float = m[0, 0]
    for i in range(1, n):
        smallest = min(smallest, m[i, i])
    return smallest


@_jit
def _chain(
    q: FloatArray,
    offsets: FloatArray,
    axes: FloatArray,
    tcp: FloatArray,
    rotation: FloatArray,
    joint_positions: FloatArray,
    joint_axes: FloatArray,
) -> FloatArray:
    """Walk the chain in scalars (no temporaries): fills ``rotation`` (3, 3) and, when they have 7 rows,
    ``joint_positions`` and ``joint_axes`` (world, (7, 3)); returns the TCP position (3,)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    px, py, pz = 0.0, 0.0, 0.0
    keep = joint_positions.shape[0] == q.shape[0]
    for i in range(q.shape[0]):
        ox, oy, oz = offsets[i, 0], offsets[i, 1], offsets[i, 2]
        px += r00 * ox + r01 * oy + r02 * oz
        py += r10 * ox + r11 * oy + r12 * oz
        pz += r20 * ox + r21 * oy + r22 * oz
        x, y, z = axes[i, 0], axes[i, 1], axes[i, 2]
        if keep:
            joint_positions[i, 0], joint_positions[i, 1], joint_positions[i, 2] = px, py, pz
            joint_axes[i, 0] = r00 * x + r01 * y + r02 * z
            joint_axes[i, 1] = r10 * x + r11 * y + r12 * z
            joint_axes[i, 2] = r20 * x + r21 * y + r22 * z
        c, sn = np.cos(q[i]), np.sin(q[i])
        k = 1.0 - c
        a00, a01, a02 = c + x * x * k, x * y * k - z * sn, x * z * k + y * sn
        a10, a11, a12 = y * x * k + z * sn, c + y * y * k, y * z * k - x * sn
        a20, a21, a22 = z * x * k - y * sn, z * y * k + x * sn, c + z * z * k
        r00, r01, r02 = (
            r00 * a00 + r01 * a10 + r02 * a20,
            r00 * a01 + r01 * a11 + r02 * a21,
            r00 * a02 + r01 * a12 + r02 * a22,
        )
        r10, r11, r12 = (
            r10 * a00 + r11 * a10 + r12 * a20,
            r10 * a01 + r11 * a11 + r12 * a21,
            r10 * a02 + r11 * a12 + r12 * a22,
        )
        r20, r21, r22 = (
            r20 * a00 + r21 * a10 + r22 * a20,
            r20 * a01 + r21 * a11 + r22 * a21,
            r20 * a02 + r21 * a12 + r22 * a22,
        )
    rotation[0, 0], rotation[0, 1], rotation[0, 2] = r00, r01, r02
    rotation[1, 0], rotation[1, 1], rotation[1, 2] = r10, r11, r12
    rotation[2, 0], rotation[2, 1], rotation[2, 2] = r20, r21, r22
    tx, ty, tz = tcp[0], tcp[1], tcp[2]
    return np.array(
        [px + r00 * tx + r01 * ty + r02 * tz, py + r10 * tx + r11 * ty + r12 * tz, pz + r20 * tx + r21 * ty + r22 * tz]
    )


@_jit
def forward_kinematics(
    q: FloatArray, offsets: FloatArray, axes: FloatArray, tcp: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """TCP pose and joint frames: ``(p (3,), R (3, 3), joint_positions (7, 3), joint_axes_world (7, 3))``."""
    rotation = np.empty((3, 3))
    joint_positions = np.empty((q.shape[0], 3))
    joint_axes = np.empty((q.shape[0], 3))
    position = _chain(q, offsets, axes, tcp, rotation, joint_positions, joint_axes)
    return position, rotation, joint_positions, joint_axes


@_jit
def tcp_pose(q: FloatArray, offsets: FloatArray, axes: FloatArray, tcp: FloatArray) -> tuple[FloatArray, FloatArray]:
    """TCP position (3,) and rotation (3, 3) only."""
    rotation = np.empty((3, 3))
    no_frames = np.empty((0, 3))
    return _chain(q, offsets, axes, tcp, rotation, no_frames, no_frames), rotation


@_jit
def tcp_jacobian(p: FloatArray, joint_positions: FloatArray, joint_axes: FloatArray) -> FloatArray:
    """Geometric Jacobian at the TCP, world axes (LOCAL_WORLD_ALIGNED), (6, 7)."""
    n = joint_positions.shape[0]
    jac = np.empty((6, n))
    for i in range(n):
        w = joint_axes[i]
        r = p - joint_positions[i]
        jac[0, i] = w[1] * r[2] - w[2] * r[1]
        jac[1, i] = w[2] * r[0] - w[0] * r[2]
        jac[2, i] = w[0] * r[1] - w[1] * r[0]
        jac[3, i] = w[0]
        jac[4, i] = w[1]
        jac[5, i] = w[2]
    return jac


@_jit
def _quat_from_matrix(m: FloatArray) -> FloatArray:
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    q = np.empty(4)
    if trace > 0.0:
        r = np.sqrt(1.0 + trace) * 2.0
        q[0], q[1], q[2], q[3] = 0.25 * r, (m[2, 1] - m[1, 2]) / r, (m[0, 2] - m[2, 0]) / r, (m[1, 0] - m[0, 1]) / r
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        r = np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2.0
        q[0], q[1], q[2], q[3] = (m[2, 1] - m[1, 2]) / r, 0.25 * r, (m[0, 1] + m[1, 0]) / r, (m[0, 2] + m[2, 0]) / r
    elif m[1, 1] > m[2, 2]:
        r = np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2.0
        q[0], q[1], q[2], q[3] = (m[0, 2] - m[2, 0]) / r, (m[0, 1] + m[1, 0]) / r, 0.25 * r, (m[1, 2] + m[2, 1]) / r
    else:
        r = np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2.0
        q[0], q[1], q[2], q[3] = (m[1, 0] - m[0, 1]) / r, (m[0, 2] + m[2, 0]) / r, (m[1, 2] + m[2, 1]) / r, 0.25 * r
    q /= np.sqrt(_dot(q, q))
    if q[0] < 0.0:
        q = -q
    return q


@_jit
def _rotation_error(quat_d: FloatArray, quat: FloatArray) -> FloatArray:
    """``2 log(Q_d Q^-1)`` (eq. 7), (3,)."""
    aw, ax, ay, az = quat_d[0], quat_d[1], quat_d[2], quat_d[3]
    bw, bx, by, bz = quat[0], -quat[1], -quat[2], -quat[3]
    w = aw * bw - ax * bx - ay * by - az * bz
    v = np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )
    if w < 0.0:
        w, v = -w, -v
    sin_half = np.sqrt(_dot(v, v))
    factor = 2.0 if sin_half < 1e-12 else 2.0 * np.arctan2(sin_half, w) / sin_half
    result: FloatArray = factor * v
    return result


@_jit
def _householder_pinv(jac: FloatArray) -> tuple[FloatArray, float]:
    """Moore-Penrose inverse of a full-row-rank (m, n) ``jac`` from a thin QR of ``jac^T = Q R``:
    ``J^+ = Q R^-T``; as accurate as an SVD (error ~ cond(J) eps). Also returns ``1 / ||R^-1||_F``, a lower
    bound of the smallest singular value (0 when ``R`` is singular). Scalar loops: no temporaries."""
    m, n = jac.shape
    a = np.empty((n, m))  # jac^T, reduced in place to R
    for i in range(n):
        for j in range(m):
            a[i, j] = jac[j, i]
    v = np.zeros((m, n))  # Householder vectors, row k acting on entries k..n-1
    for k in range(m):
        norm = 0.0
        for i in range(k, n):
            norm += a[i, k] * a[i, k]
        norm = np.sqrt(norm)
        if norm == 0.0:
            continue
        for i in range(k, n):
            v[k, i] = a[i, k]
        v[k, k] += norm if a[k, k] >= 0.0 else -norm
        length = 0.0
        for i in range(k, n):
            length += v[k, i] * v[k, i]
        length = np.sqrt(length)
        for i in range(k, n):
            v[k, i] /= length
        for j in range(k, m):
            projection = 0.0
            for i in range(k, n):
                projection += v[k, i] * a[i, j]
            for i in range(k, n):
                a[i, j] -= 2.0 * projection * v[k, i]
    inv_r = np.zeros((m, m))  # R^-1 by back substitution
    frobenius = 0.0
    for i in range(m - 1, -1, -1):
        if a[i, i] == 0.0:
            return np.zeros((n, m)), 0.0
        inv_r[i, i] = 1.0 / a[i, i]
        for j in range(i + 1, m):
            acc = 0.0
            for r in range(i + 1, j + 1):
                acc += a[i, r] * inv_r[r, j]
            inv_r[i, j] = -acc / a[i, i]
        for j in range(i, m):
            frobenius += inv_r[i, j] * inv_r[i, j]
    q = np.zeros((n, m))  # thin Q = H_0 ... H_{m-1} I[:, :m]
    for i in range(m):
        q[i, i] = 1.0
    for k in range(m - 1, -1, -1):
        for j in range(m):
            projection = 0.0
            for i in range(k, n):
                projection += v[k, i] * q[i, j]
            for i in range(k, n):
                q[i, j] -= 2.0 * projection * v[k, i]
    pinv = np.zeros((n, m))  # Q R^-T
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for r in range(j, m):
                acc += q[i, r] * inv_r[j, r]
            pinv[i, j] = acc
    return pinv, 1.0 / np.sqrt(frobenius)


@_jit
def damped_pseudo_inverse(jac: FloatArray) -> FloatArray:
    """Same matrix as :func:`bfr_gym.control.linalg.damped_pseudo_inverse` for an (m, n) ``jac``, m <= n."""
    m = jac.shape[0]
    if m == 0:
        return np.zeros((jac.shape[1], 0))
    pinv, sigma_min_bound = _householder_pinv(jac)
    if sigma_min_bound >= SINGULAR_VALUE_THRESHOLD:
        return pinv  # sigma_min >= threshold: no damping, the exact Moore-Penrose inverse
    gram = _mm(jac, jac.T.copy())
    threshold_sq = SINGULAR_VALUE_THRESHOLD**2
    sigma_min_sq = max(0.0, _smallest_eigenvalue(gram))
    if sigma_min_sq >= threshold_sq:
        return pinv
    damping = MAX_DAMPING * np.sqrt(1.0 - sigma_min_sq / threshold_sq)
    # J^T (J J^T + lambda^2 I)^-1 is the first n rows of the pseudo-inverse of [J, lambda I]: by QR, no
    # squared condition number.
    augmented = np.zeros((m, jac.shape[1] + m))
    augmented[:, : jac.shape[1]] = jac
    for i in range(m):
        augmented[i, jac.shape[1] + i] = damping
    return _householder_pinv(augmented)[0][: jac.shape[1]].copy()


@_jit
def _to_task(frame_t: FloatArray, vector: FloatArray) -> FloatArray:
    out = np.empty(6)
    out[:3] = _mv(frame_t, vector[:3])
    out[3:] = _mv(frame_t, vector[3:])
    return out


def chain(tcp_offset: float) -> FloatArray:
    """The LWR4+ chain for these kernels: rows 0-6 joint offsets [m], 7-13 joint axes, 14 the frame's
    offset along the last body's z [m] (flange offset + tool length for the TCP), shape (15, 3)."""
    rows = [j.offset for j in LWR4_JOINTS] + [j.axis for j in LWR4_JOINTS] + [(0.0, 0.0, tcp_offset)]
    return np.array(rows, dtype=np.float64)


@_jit
def solve_ik(
    chain: FloatArray,
    position: FloatArray,
    quat: FloatArray,
    seed: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    tolerance: float,
    max_iterations: int,
) -> tuple[bool, FloatArray, float]:
    """Same Newton iteration as :func:`bfr_gym.robot.ik.solve_ik`: ``(found, q, last error norm)``."""
    q = seed.copy()
    error = np.empty(6)
    norm = np.inf
    for _ in range(max_iterations):
        p, rotation, joint_positions, joint_axes = forward_kinematics(q, chain[0:7], chain[7:14], chain[14])
        error[:3] = position - p
        error[3:] = _rotation_error(quat, _quat_from_matrix(rotation))
        norm = np.sqrt(_dot(error, error))
        if norm < tolerance:
            return bool(np.all(q > lower) and np.all(q < upper)), q, norm
        q = q + _mv(damped_pseudo_inverse(tcp_jacobian(p, joint_positions, joint_axes)), error)
    return False, q, norm


# Layout of the packed arrays (built once per controller by ``pack_task``):
#   chain (15, 3): rows 0-6 joint offsets, 7-13 joint axes, 14 the TCP offset in the last body [m].
#   limits (3, 7): velocity limits [rad/s], lower and upper position limits [rad].
#   gains (2, 6): K_p [1/s], saturation limit xbar [m/s, rad/s].
#   task (14,): start (3) [m], delta = end - start (3) [m], Q_d (4), duration [s], bound gain, shrink flag, dt [s].
#   frame_t (3, 3): task frame transposed (task from world).
#   caps (2, k): lower and upper deviation caps of the free axes [m, rad].
TASK_SIZE = 14


@_jit
def _progress(t: float, duration: float) -> float:
    return min(1.0, max(0.0, t / duration))


@_jit
def _error_bounds(s: float, task: FloatArray, caps: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Bounds on ``e = -deviation`` of the free axes at ``s``, (k,) each."""
    if task[12] != 0.0:
        delta = task[3:6]
        room = task[11] * (1.0 - s) * np.sqrt(_dot(delta, delta))
        lower, upper = np.maximum(caps[0], -room), np.minimum(caps[1], room)
    else:
        lower, upper = caps[0], caps[1]
    return -upper, -lower


@_jit
def _task_error(q: FloatArray, t: float, chain: FloatArray, task: FloatArray, frame_t: FloatArray) -> FloatArray:
    """Eq. (7) error in the task frame at ``(q, t)``, (6,)."""
    p, rotation = tcp_pose(q, chain[0:7], chain[7:14], chain[14])
    s = _progress(t, task[10])
    error = np.empty(6)
    error[:3] = task[0:3] + s * task[3:6] - p
    error[3:] = _rotation_error(task[6:10], _quat_from_matrix(rotation))
    return _to_task(frame_t, error)


@_jit
def deviation(
    q: FloatArray, t: float, chain: FloatArray, task: FloatArray, frame_t: FloatArray, caps: FloatArray, free: IntArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Same as the reference's ``deviation``: ``(deviation, lower, upper)``, (6,) each."""
    e_lo, e_hi = _error_bounds(_progress(t, task[10]), task, caps)
    lower, upper = np.zeros(6), np.zeros(6)
    lower[free], upper[free] = -e_hi, -e_lo
    return -_task_error(q, t, chain, task, frame_t), lower, upper


@_jit
def _clip(value: FloatArray, low: FloatArray, high: FloatArray) -> FloatArray:
    return np.minimum(np.maximum(value, low), high)


@_jit
def compute(
    q: FloatArray,
    t: float,
    qdot_n: FloatArray,
    chain: FloatArray,
    limits: FloatArray,
    gains: FloatArray,
    task: FloatArray,
    frame_t: FloatArray,
    caps: FloatArray,
    free: IntArray,
    constrained: IntArray,
) -> tuple[FloatArray, float, FloatArray, FloatArray, FloatArray, float, bool, float, NDArray[np.bool_]]:
    """The fields of the reference's ``ControlStep``: ``(qdot_c, s, error, bound_lower, bound_upper,
    self_motion_scale, task_velocity_limited, predicted_violation, at_limit)`` (``at_limit``: (7,) flags)."""
    velocity_limits, lower_limits, upper_limits = limits[0], limits[1], limits[2]
    kp, dt, duration = gains[0], task[13], task[10]
    p, rotation, joint_positions, joint_axes = forward_kinematics(q, chain[0:7], chain[7:14], chain[14])
    s = _progress(t, duration)
    error_world = np.empty(6)
    error_world[:3] = task[0:3] + s * task[3:6] - p
    error_world[3:] = _rotation_error(task[6:10], _quat_from_matrix(rotation))
    error = _to_task(frame_t, error_world)
    v_world = np.zeros(6)
    if 0.0 <= t < duration:
        v_world[:3] = task[3:6] / duration
    v_d = _to_task(frame_t, v_world)
    jac_world = tcp_jacobian(p, joint_positions, joint_axes)
    jac = np.empty_like(jac_world)
    jac[:3] = _mm(frame_t, jac_world[:3])
    jac[3:] = _mm(frame_t, jac_world[3:])

    t_next = t + dt
    kp_free = kp[free]
    e_lo, e_hi = _error_bounds(s, task, caps)
    e_lo_next, e_hi_next = _error_bounds(_progress(t_next, duration), task, caps)
    # Eq. (12) with the bounds' inward motion taken off, the saturation shrunk to fit (safety.py).
    rate_lo = np.maximum(0.0, (e_lo_next - e_lo) / dt)
    rate_hi = np.maximum(0.0, (e_hi - e_hi_next) / dt)
    xbar = np.minimum(np.maximum(0.5 * (kp_free * (e_hi - e_lo) - rate_lo - rate_hi), 0.0), gains[1][free])
    lower_edge = (e_lo + rate_lo / kp_free) - (-xbar) / kp_free
    upper_edge = (e_hi - rate_hi / kp_free) - xbar / kp_free
    middle = 0.5 * (lower_edge + upper_edge)
    inverted = lower_edge > upper_edge
    lower_edge = np.where(inverted, middle, lower_edge)
    upper_edge = np.where(inverted, middle, upper_edge)

    error_hat = error.copy()
    e_free = error[free]
    error_hat[free] = np.where(
        e_free > upper_edge, e_free - upper_edge, np.where(e_free < lower_edge, e_free - lower_edge, 0.0)
    )  # eq. (8)

    jac_a = jac[constrained]
    self_motion = _mv(jac, qdot_n - _mv(damped_pseudo_inverse(jac_a), _mv(jac_a, qdot_n)))  # eq. (9)
    saturated = np.zeros(6)
    saturated[free] = np.minimum(np.maximum(self_motion[free], -xbar), xbar)  # eq. (11)

    pinv = damped_pseudo_inverse(jac)
    lowest = v_d[free] + (e_free - e_hi_next) / dt
    highest = v_d[free] + (e_free - e_lo_next) / dt
    null_projected = qdot_n - _mv(pinv, _mv(jac, qdot_n))

    def command(scale: float, pullback: float, correction: FloatArray) -> FloatArray:  # eqs. (10) and (5)
        scaled_error = error_hat.copy()
        scaled_error[free] *= pullback
        task_velocity = v_d + kp * scaled_error + scale * saturated
        task_velocity[free] = _clip(task_velocity[free], lowest, highest) + correction
        return _mv(pinv, task_velocity) + scale * null_projected

    def excess(qdot: FloatArray) -> FloatArray:
        nxt = _task_error(q + dt * qdot, t_next, chain, task, frame_t)[free]
        return nxt - _clip(nxt, e_lo_next, e_hi_next)

    def feasible(qdot: FloatArray) -> bool:
        if np.any(np.abs(qdot) > velocity_limits):
            return False
        ex = np.abs(excess(qdot))
        return ex.size == 0 or ex.max() <= CHECK_SLACK

    zero_correction = np.zeros(free.shape[0])
    scale, task_limited = 1.0, False
    qdot_c = command(1.0, 1.0, zero_correction)
    if not feasible(qdot_c):
        scale = 0.0
        qdot_c = command(0.0, 1.0, zero_correction)
        newton_pullback = 1.0
        if np.any(np.abs(qdot_c) > velocity_limits):  # give up the free directions' pull-back first
            task_limited = True
            newton_pullback = 0.0
            qdot_c = command(0.0, 0.0, zero_correction)
            if np.any(np.abs(qdot_c) > velocity_limits):
                newton_pullback = -1.0  # then slow everything
                qdot_c = qdot_c / np.max(np.abs(qdot_c) / velocity_limits)
            elif feasible(qdot_c):
                newton_pullback = -1.0
                low, high = 0.0, 1.0
                for _ in range(SCALE_BISECTION_STEPS):
                    mid = 0.5 * (low + high)
                    if feasible(command(0.0, mid, zero_correction)):
                        low = mid
                    else:
                        high = mid
                qdot_c = command(0.0, low, zero_correction)
        elif feasible(qdot_c):
            newton_pullback = -1.0
            low, high = 0.0, 1.0
            for _ in range(SCALE_BISECTION_STEPS):
                mid = 0.5 * (low + high)
                if feasible(command(mid, 1.0, zero_correction)):
                    low = mid
                else:
                    high = mid
            scale = low
            qdot_c = command(low, 1.0, zero_correction)
        if newton_pullback >= 0.0:  # curvature: Newton-correct the linearised step-ahead clamp
            correction = np.zeros(free.shape[0])
            for _ in range(NEWTON_CORRECTIONS):
                correction = correction + excess(qdot_c) / dt
                candidate = command(0.0, newton_pullback, correction)
                if np.any(np.abs(candidate) > velocity_limits):
                    break
                qdot_c = candidate
                if feasible(qdot_c):
                    break
    predicted = 0.0
    if scale != 1.0:
        ex = np.abs(excess(qdot_c))
        predicted = ex.max() if ex.size else 0.0
    q_next = q + dt * qdot_c
    at_limit = (q_next >= upper_limits) | (q_next <= lower_limits)
    bound_lower, bound_upper = np.zeros(6), np.zeros(6)
    bound_lower[free], bound_upper[free] = -e_hi, -e_lo
    return qdot_c, s, error, bound_lower, bound_upper, scale, task_limited, predicted, at_limit


@_jit
def advance_kinematic(
    q: FloatArray,
    first_step: int,
    qdot_n: FloatArray,
    steps: int,
    tolerance: float,
    chain: FloatArray,
    limits: FloatArray,
    gains: FloatArray,
    task: FloatArray,
    frame_t: FloatArray,
    caps: FloatArray,
    free: IntArray,
    constrained: IntArray,
) -> tuple[FloatArray, FloatArray, int, int, bool, bool, float, bool]:
    """Up to ``steps`` control periods from control step ``first_step`` (time ``first_step * dt``) on the
    kinematic plant with ``qdot_n`` held.

    Returns ``(q, last qdot_c, steps done, 1-based joint at its limit or 0, bound exceeded by more than
    tolerance, stopped because the next step would leave the bounds by more than tolerance, sum of
    self-motion scales, task velocity limited)``; stops before a step that would take a joint to its limit
    or a deviation out of its bounds, as the reference env loop does.
    """
    dt = task[13]
    qdot_c = np.zeros(q.shape[0])
    exceeded, limited, scale_sum = False, False, 0.0
    for k in range(first_step, first_step + steps):
        qdot, _, _, _, _, scale, task_limited, predicted, at_limit = compute(
            q, k * dt, qdot_n, chain, limits, gains, task, frame_t, caps, free, constrained
        )
        scale_sum += scale
        limited |= task_limited
        if np.any(at_limit):
            return q, qdot_c, k - first_step, int(np.argmax(at_limit)) + 1, exceeded, False, scale_sum, limited
        if predicted > tolerance:
            return q, qdot_c, k - first_step, 0, exceeded, True, scale_sum, limited
        q = q + dt * qdot
        qdot_c = qdot
        dev, lower, upper = deviation(q, (k + 1) * dt, chain, task, frame_t, caps, free)
        if np.any(dev[free] > upper[free] + tolerance) or np.any(dev[free] < lower[free] - tolerance):
            exceeded = True
    return q, qdot_c, steps, 0, exceeded, False, scale_sum, limited
