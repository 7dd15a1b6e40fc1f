"""Compiled (numba) twin of :meth:`BoundedRedundancyController.compute` for the built-in tasks.

The reference in ``controller.py`` is the specification; this module computes the same command
(tested to 1e-12) without Python overhead, for tasks made of a :class:`~bfr_gym.paths.LinePath`,
:class:`~bfr_gym.control.region.ConstantBounds` or :class:`~bfr_gym.control.region.GoalShrinkingBounds`
and a constant task frame. Differences in *how*, not *what*:

* forward kinematics and the TCP Jacobian from the parameter table (the same chain pinocchio builds
  from the generated MJCF; tested to 1e-12 against it);
* one Householder QR of ``[J_A; J_F]^T`` per step instead of two SVDs: ``J_A``'s QR is its first
  reflections, and ``J^#``, eq. (9)'s and eq. (5)'s projectors are applied to vectors as reflections
  (as accurate as an SVD, error ~ cond(J) eps); the smallest singular value, needed only to decide on
  damping, is bounded below by ``1 / ||R^-1||_F`` and computed exactly (Jacobi eigenvalues) only when
  that bound falls under the threshold; with damping, ``J^T (J J^T + lambda^2 I)^-1`` as the QR
  pseudo-inverse of ``[J, lambda I]``;
* no allocation inside a step: one scratch array per controller (:func:`workspace`), which also caches
  the forward kinematics of the last two configurations, so that the exact check of the next pose is
  also the next step's kinematics and the env's measurement;
* small loops instead of BLAS (numba's matrix product would need SciPy, and these are 6 x 7);
* the kernels work on borrowed arrays (:func:`borrowed`), so that making views counts no references.

Measured on this 2-core machine (``scripts/bench.py``), per control step in the env's loop: 11.5 us
with allocating array code, 6.7 us without allocations and with the cache, 4.0 us with one
factorisation (all three while other jobs loaded both cores); then 6.3 us before borrowing and 3.5 us
with it (medians of 3 and 5 bench runs, about 1.7 and 1.2 times the kinematics floor).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, TypeVar, cast

import numba
import numpy as np
from numba.core import types
from numba.extending import intrinsic
from numpy.typing import NDArray

from bfr_gym.control.linalg import MAX_DAMPING, SINGULAR_VALUE_THRESHOLD
from bfr_gym.control.safety import CHECK_SLACK, NEWTON_CORRECTIONS, SCALE_BISECTION_STEPS
from bfr_gym.robot.lwr4 import LWR4_JOINTS

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
_Function = TypeVar("_Function", bound=Callable[..., Any])
_Array = TypeVar("_Array", bound=NDArray[Any])


def _jit(function: _Function) -> _Function:
    """Compile with numba (cached on disk next to this file); keeps the signature for type checkers."""
    return cast(_Function, numba.njit(cache=True, error_model="numpy")(function))


class _Borrow(Protocol):
    def __call__(self, array: _Array) -> _Array: ...


def _borrowed_typing(typingctx: Any, array: Any) -> Any:
    """``borrowed(array)``: ``array`` without its memory owner, for use while the caller holds the original.

    Each view numba makes of an owned array (a slice, a row, a reshape) increments and later decrements the
    owner's reference count with atomic instructions; the control step makes about a hundred views of its
    scratch array, and those atomics took a third of its time (perf, on this machine). Views of a borrowed
    array carry no owner, so they count nothing.

    Rules: a kernel borrows its inputs once, into new names, and passes the borrowed arrays down; only
    inputs and scratch are borrowed, never an output the caller reads back (a slice assignment into a
    borrowed output argument of ``_step`` was lost in testing); none is ever returned to Python.
    """
    if not isinstance(array, types.Array):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        result = context.make_array(array)(context, builder, value=args[0])  # a copy of the array's struct
        result.meminfo = result.meminfo.type(None)  # an LLVM type called with None is its null constant
        result.parent = result.parent.type(None)
        return result._getvalue()

    return array(array), codegen


borrowed = cast(_Borrow, intrinsic(_borrowed_typing))


@_jit
def _borrow_packed(
    chain: FloatArray,
    limits: FloatArray,
    gains: FloatArray,
    task: FloatArray,
    frame_t: FloatArray,
    caps: FloatArray,
    free: IntArray,
    constrained: IntArray,
    work: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, IntArray, IntArray, FloatArray]:
    """:func:`borrowed` of each array of a controller's ``packed`` tuple, in its order."""
    return (
        borrowed(chain), borrowed(limits), borrowed(gains), borrowed(task), borrowed(frame_t),
        borrowed(caps), borrowed(free), borrowed(constrained), borrowed(work),
    )  # fmt: skip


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


#: Layout of a forward-kinematics result (``_chain``'s ``out``): TCP position (3), rotation row-major (9),
#: joint positions (7 x 3), joint axes (7 x 3), world frame.
_FK_P, _FK_R, _FK_JP, _FK_JA, FK_SIZE = 0, 3, 12, 33, 54


@_jit
def _chain(q: FloatArray, chain: FloatArray, out: FloatArray) -> None:
    """Walk the chain (15, 3) in scalars into the flat ``out`` (FK_SIZE,): no temporaries and no views, which
    at this size cost as much as the arithmetic."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    px, py, pz = 0.0, 0.0, 0.0
    for i in range(7):
        ox, oy, oz = chain[i, 0], chain[i, 1], chain[i, 2]
        px += r00 * ox + r01 * oy + r02 * oz
        py += r10 * ox + r11 * oy + r12 * oz
        pz += r20 * ox + r21 * oy + r22 * oz
        x, y, z = chain[7 + i, 0], chain[7 + i, 1], chain[7 + i, 2]
        out[_FK_JP + 3 * i], out[_FK_JP + 3 * i + 1], out[_FK_JP + 3 * i + 2] = px, py, pz
        out[_FK_JA + 3 * i] = r00 * x + r01 * y + r02 * z
        out[_FK_JA + 3 * i + 1] = r10 * x + r11 * y + r12 * z
        out[_FK_JA + 3 * i + 2] = r20 * x + r21 * y + r22 * z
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
    out[_FK_R], out[_FK_R + 1], out[_FK_R + 2] = r00, r01, r02
    out[_FK_R + 3], out[_FK_R + 4], out[_FK_R + 5] = r10, r11, r12
    out[_FK_R + 6], out[_FK_R + 7], out[_FK_R + 8] = r20, r21, r22
    tx, ty, tz = chain[14, 0], chain[14, 1], chain[14, 2]
    out[_FK_P] = px + r00 * tx + r01 * ty + r02 * tz
    out[_FK_P + 1] = py + r10 * tx + r11 * ty + r12 * tz
    out[_FK_P + 2] = pz + r20 * tx + r21 * ty + r22 * tz


@_jit
def forward_kinematics(q: FloatArray, chain: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """TCP pose and joint frames: ``(p (3,), R (3, 3), joint_positions (7, 3), joint_axes_world (7, 3))``."""
    out = np.empty(FK_SIZE)
    _chain(q, chain, out)
    return (
        out[_FK_P : _FK_P + 3].copy(),
        out[_FK_R : _FK_R + 9].copy().reshape((3, 3)),
        out[_FK_JP : _FK_JP + 21].copy().reshape((7, 3)),
        out[_FK_JA : _FK_JA + 21].copy().reshape((7, 3)),
    )


@_jit
def tcp_jacobian(p: FloatArray, joint_positions: FloatArray, joint_axes: FloatArray) -> FloatArray:
    """Geometric Jacobian at the TCP, world axes (LOCAL_WORLD_ALIGNED), (6, 7)."""
    jac = np.empty((6, joint_positions.shape[0]))
    _tcp_jacobian_into(p, joint_positions, joint_axes, jac)
    return jac


@_jit
def _tcp_jacobian_into(p: FloatArray, joint_positions: FloatArray, joint_axes: FloatArray, jac: FloatArray) -> None:
    for i in range(joint_positions.shape[0]):
        w = joint_axes[i]
        r = p - joint_positions[i]
        jac[0, i] = w[1] * r[2] - w[2] * r[1]
        jac[1, i] = w[2] * r[0] - w[0] * r[2]
        jac[2, i] = w[0] * r[1] - w[1] * r[0]
        jac[3, i] = w[0]
        jac[4, i] = w[1]
        jac[5, i] = w[2]


@_jit
def _quat_from_matrix(m: FloatArray) -> FloatArray:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (3, 3)."""
    q = np.empty(4)
    quat_into(m.copy().ravel(), q)
    return q


@_jit
def _rotation_error_into(quat_d: FloatArray, quat: FloatArray, out: FloatArray) -> None:
    """``2 log(Q_d Q^-1)`` (eq. 7) into ``out`` (3,)."""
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


@_jit
def _rotation_error(quat_d: FloatArray, quat: FloatArray) -> FloatArray:
    """``2 log(Q_d Q^-1)`` (eq. 7), (3,)."""
    out = np.empty(3)
    _rotation_error_into(quat_d, quat, out)
    return out


@_jit
def _householder_pinv(jac: FloatArray) -> tuple[FloatArray, float]:
    """Moore-Penrose inverse of a full-row-rank (m, n) ``jac`` (m <= 6, n <= 13) and a lower bound of its
    smallest singular value, in new arrays (see :func:`_qr_pinv_into`)."""
    out = np.empty((jac.shape[1], jac.shape[0]))
    bound = _qr_pinv_into(jac, out, np.empty(WORKSPACE_SIZE))
    return out, bound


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


def chain(tcp_offset: float) -> FloatArray:
    """The LWR4+ chain for these kernels: rows 0-6 joint offsets [m], 7-13 joint axes, 14 the frame's
    offset along the last body's z [m] (flange offset + tool length for the TCP), shape (15, 3)."""
    rows = [j.offset for j in LWR4_JOINTS] + [j.axis for j in LWR4_JOINTS] + [(0.0, 0.0, tcp_offset)]
    return np.array(rows, dtype=np.float64)


# Layout of the packed arrays (built once per controller by ``BoundedRedundancyController``):
#   chain (15, 3): rows 0-6 joint offsets, 7-13 joint axes, 14 the TCP offset in the last body [m].
#   limits (3, 7): velocity limits [rad/s], lower and upper position limits [rad].
#   gains (3, 6): K_p [1/s], saturation limit xbar [m/s, rad/s], tracking tolerance of the non-free axes [m, rad].
#   task (14,): start (3) [m], delta = end - start (3) [m], Q_d (4), duration [s], bound gain, shrink flag, dt [s].
#   frame_t (3, 3): task frame transposed (task from world).
#   caps (2, k): lower and upper deviation caps of the free axes [m, rad].
TASK_SIZE = 14

# The control step works in one flat scratch array (``workspace()``), cut into named views below, so that a
# step allocates nothing (at 7 x 6 sizes, allocations cost as much as the arithmetic). It also caches
# forward kinematics for the two configurations seen last: the exact check of the next pose is the next
# step's kinematics and the env's bound measurement, so the common step evaluates the chain once.
_CACHE_SLOTS = 2
_SLOT_SIZE = 7 + FK_SIZE  # q, then _chain's output
_LAYOUT = (
    ("cache", _CACHE_SLOTS * _SLOT_SIZE),
    ("cache_state", 3),  # slot 0 valid, slot 1 valid, slot used last
    ("error", 6), ("v_d", 6), ("jac", 42), ("pinv", 42), ("pinv_a", 42),
    ("qr_a", 78), ("qr_v", 78), ("qr_inv_r", 36), ("qr_q", 78),  # up to (6, 13): [J, lambda I] when damped
    ("e_lo", 6), ("e_hi", 6), ("e_lo_next", 6), ("e_hi_next", 6), ("xbar", 6),
    ("error_hat", 6), ("saturated", 6), ("lowest", 6), ("highest", 6),
    ("null_projected", 7), ("task_velocity", 6), ("candidate", 7), ("q_next", 7), ("excess", 6),
    ("correction", 6), ("temp6", 6), ("temp7", 7), ("quat", 4), ("world_error", 6), ("measure_lo", 6),
    ("measure_hi", 6), ("rows", 42), ("f_r", 42), ("f_v", 42), ("f_inv_r", 36),
)  # fmt: skip
_OFFSETS = {}
_offset = 0
for _name, _size in _LAYOUT:
    _OFFSETS[_name] = (_offset, _offset + _size)
    _offset += _size
WORKSPACE_SIZE = _offset


def workspace() -> FloatArray:
    """Scratch memory for :func:`compute`, :func:`deviation` and :func:`advance_kinematic`, (WORKSPACE_SIZE,).

    One per controller; the kernels keep their kinematics cache in it, so it must not be shared between
    controllers of different robots or tools (it is keyed by configuration only)."""
    return np.zeros(WORKSPACE_SIZE)


def _span(name: str) -> tuple[int, int]:
    return _OFFSETS[name]


# Compile-time constants for the views (numba freezes module-level tuples of ints).
_CACHE, _CACHE_STATE = _span("cache"), _span("cache_state")
_ERROR, _V_D, _JAC, _PINV, _PINV_A = (_span(n) for n in ("error", "v_d", "jac", "pinv", "pinv_a"))
_QR_A, _QR_V, _QR_INV_R, _QR_Q = (_span(n) for n in ("qr_a", "qr_v", "qr_inv_r", "qr_q"))
_E_LO, _E_HI, _E_LO_NEXT, _E_HI_NEXT, _XBAR = (_span(n) for n in ("e_lo", "e_hi", "e_lo_next", "e_hi_next", "xbar"))
_ERROR_HAT, _SATURATED, _LOWEST, _HIGHEST = (_span(n) for n in ("error_hat", "saturated", "lowest", "highest"))
_NULL, _TASK_V, _CANDIDATE, _Q_NEXT, _EXCESS = (
    _span(n) for n in ("null_projected", "task_velocity", "candidate", "q_next", "excess")
)
_CORRECTION, _TEMP6, _TEMP7, _QUAT = (_span(n) for n in ("correction", "temp6", "temp7", "quat"))
_WORLD_ERROR, _MEASURE_LO, _MEASURE_HI = (_span(n) for n in ("world_error", "measure_lo", "measure_hi"))
_ROWS, _F_R, _F_V, _F_INV_R = (_span(n) for n in ("rows", "f_r", "f_v", "f_inv_r"))


@_jit
def progress(t: float, duration: float) -> float:
    """Path parameter ``s`` in [0, 1] at time ``t`` [s] of a path lasting ``duration`` [s]."""
    return min(1.0, max(0.0, t / duration))


@_jit
def cached_kinematics(q: FloatArray, chain: FloatArray, work: FloatArray) -> FloatArray:
    """Forward kinematics at ``q`` from the cache, or computed into its least recently used slot: the
    slot's flat view ``[q (7), p (3), R (9), joint positions (21), joint axes (21)]``."""
    cache = work[_CACHE[0] : _CACHE[1]]
    state = work[_CACHE_STATE[0] : _CACHE_STATE[1]]
    for slot in range(_CACHE_SLOTS):
        if state[slot] != 0.0:
            entry = cache[slot * _SLOT_SIZE : (slot + 1) * _SLOT_SIZE]
            same = True
            for i in range(7):
                if entry[i] != q[i]:
                    same = False
                    break
            if same:
                state[2] = slot
                return entry
    slot = 1 - int(state[2])
    entry = cache[slot * _SLOT_SIZE : (slot + 1) * _SLOT_SIZE]
    entry[:7] = q
    _chain(q, chain, entry[7:])
    state[slot], state[2] = 1.0, slot
    return entry


@_jit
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


@_jit
def task_error_into(entry: FloatArray, t: float, task: FloatArray, frame_t: FloatArray, work: FloatArray) -> float:
    """Eq. (7) error in the task frame at the cached pose ``entry`` and time ``t`` into ``error`` (6,) of
    ``work``; returns the path parameter ``s``."""
    s = progress(t, task[10])
    quat = work[_QUAT[0] : _QUAT[1]]
    quat_into(entry[10:19], quat)
    world = work[_WORLD_ERROR[0] : _WORLD_ERROR[1]]
    for i in range(3):
        world[i] = task[i] + s * task[3 + i] - entry[7 + i]
    _rotation_error_into(task[6:10], quat, world[3:])
    error = work[_ERROR[0] : _ERROR[1]]
    for block in (0, 3):
        for i in range(3):
            acc = 0.0
            for c in range(3):
                acc += frame_t[i, c] * world[block + c]
            error[block + i] = acc
    return s


@_jit
def error_bounds_into(s: float, task: FloatArray, caps: FloatArray, e_lo: FloatArray, e_hi: FloatArray) -> None:
    """Bounds on ``e = -deviation`` of the free axes at ``s`` into ``e_lo``, ``e_hi`` (first k entries)."""
    room = 0.0
    if task[12] != 0.0:
        room = task[11] * (1.0 - s) * np.sqrt(task[3] * task[3] + task[4] * task[4] + task[5] * task[5])
    for j in range(caps.shape[1]):
        lower, upper = caps[0, j], caps[1, j]
        if task[12] != 0.0:
            lower, upper = max(lower, -room), min(upper, room)
        e_lo[j], e_hi[j] = -upper, -lower


@_jit
def _householder_qr(
    rows: FloatArray, lead: int, a: FloatArray, v: FloatArray, inv_r: FloatArray
) -> tuple[float, float]:
    """Householder QR of ``rows^T`` for (m, n) ``rows``, m <= n: ``R`` in the upper part of ``a`` (n, m), the
    reflections in ``v`` (m, n, row k acting on entries k..n-1) and ``R^-1`` in ``inv_r`` (m, m). Returns
    ``1 / ||R^-1||_F``, a lower bound of the smallest singular value, of ``rows`` and of its first ``lead``
    rows (inf for none); ``(0, 0)`` when ``R`` is singular."""
    m, n = rows.shape
    for i in range(n):
        for j in range(m):
            a[i, j] = rows[j, i]
    for k in range(m):
        for i in range(n):
            v[k, i] = 0.0
        norm = 0.0
        for i in range(k, n):
            norm += a[i, k] * a[i, k]
        norm = np.sqrt(norm)
        if norm == 0.0:
            return 0.0, 0.0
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
    frobenius, leading = 0.0, 0.0
    for i in range(m - 1, -1, -1):
        if a[i, i] == 0.0:
            return 0.0, 0.0
        inv_r[i, i] = 1.0 / a[i, i]
        for j in range(i + 1, m):
            acc = 0.0
            for r in range(i + 1, j + 1):
                acc += a[i, r] * inv_r[r, j]
            inv_r[i, j] = -acc / a[i, i]
        for j in range(i, m):
            frobenius += inv_r[i, j] * inv_r[i, j]
            if j < lead:
                leading += inv_r[i, j] * inv_r[i, j]
    return 1.0 / float(np.sqrt(frobenius)), (np.inf if lead == 0 else 1.0 / float(np.sqrt(leading)))


@_jit
def _qr_pinv_into(jac: FloatArray, out: FloatArray, work: FloatArray) -> float:
    """Moore-Penrose inverse of a full-row-rank (m, n) ``jac`` (m <= 6, n <= 13) into ``out`` (n, m), from a
    thin QR of ``jac^T = Q R``: ``J^+ = Q R^-T``; as accurate as an SVD (error ~ cond(J) eps). Returns
    ``1 / ||R^-1||_F``, a lower bound of the smallest singular value (0, and ``out`` zero, when ``R`` is
    singular). Scalar loops over scratch from ``work``: no allocation."""
    m, n = jac.shape
    a = work[_QR_A[0] : _QR_A[0] + n * m].reshape((n, m))
    v = work[_QR_V[0] : _QR_V[0] + m * n].reshape((m, n))
    inv_r = work[_QR_INV_R[0] : _QR_INV_R[0] + m * m].reshape((m, m))
    q = work[_QR_Q[0] : _QR_Q[0] + n * m].reshape((n, m))
    bound = _householder_qr(jac, 0, a, v, inv_r)[0]
    if bound == 0.0:
        out[:, :] = 0.0
        return 0.0
    for i in range(n):
        for j in range(m):
            q[i, j] = 1.0 if i == j else 0.0
    for k in range(m - 1, -1, -1):
        for j in range(m):
            projection = 0.0
            for i in range(k, n):
                projection += v[k, i] * q[i, j]
            for i in range(k, n):
                q[i, j] -= 2.0 * projection * v[k, i]
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for r in range(j, m):
                acc += q[i, r] * inv_r[j, r]
            out[i, j] = acc
    return bound


@_jit
def _damped_pinv_into(jac: FloatArray, out: FloatArray, work: FloatArray) -> None:
    """:func:`damped_pseudo_inverse` into ``out``; allocates only near a singularity (damping needed)."""
    if jac.shape[0] == 0:
        return
    if _qr_pinv_into(jac, out, work) < SINGULAR_VALUE_THRESHOLD:
        out[:, :] = damped_pseudo_inverse(jac.copy())


@_jit
def _matvec(a: FloatArray, x: FloatArray, out: FloatArray) -> None:
    for i in range(a.shape[0]):
        acc = 0.0
        for r in range(a.shape[1]):
            acc += a[i, r] * x[r]
        out[i] = acc


# One factorisation serves both pseudo-inverses of a step. With the Jacobian's rows ordered constrained
# first, ``[J_A; J_F]^T = Q R`` (Householder), and the first m reflections are exactly those of ``J_A^T``'s own
# QR. So, while both are well-conditioned (no damping):
#   (I - J_A^+ J_A) x = H_0 ... H_{m-1} [0; (H_{m-1} ... H_0 x)_{m:}]    (eq. 9's projector)
#   (I - J^+ J) x     = the same with all 6 reflections                  (eq. 5's projector)
#   J^+ y             = H_0 ... H_5 [R^-T (P y); 0]                       (P: the row order)
# Applying reflections to vectors costs a fraction of forming Q and J^+ explicitly; near a singularity
# (damping needed) the explicit damped matrices are used instead, as in the reference.


@_jit
def _factor(rows: FloatArray, m: int, work: FloatArray) -> tuple[float, float]:
    """:func:`_householder_qr` of the step's reordered rows (6, 7) into ``work``'s factorisation buffers;
    returns the singular-value bounds of ``rows`` and of its first ``m`` (constrained) rows."""
    a = work[_F_R[0] : _F_R[1]].reshape((7, 6))
    v = work[_F_V[0] : _F_V[1]].reshape((6, 7))
    inv_r = work[_F_INV_R[0] : _F_INV_R[1]].reshape((6, 6))
    return _householder_qr(rows, m, a, v, inv_r)


@_jit
def _reflect_one(x: FloatArray, k: int, work: FloatArray) -> None:
    """Apply Householder reflection ``k`` of the factorisation to ``x`` (7,) (flat indexing: no views)."""
    base = _F_V[0] + 7 * k
    projection = 0.0
    for i in range(k, 7):
        projection += work[base + i] * x[i]
    for i in range(k, 7):
        x[i] -= 2.0 * projection * work[base + i]


@_jit
def _project_out(x: FloatArray, count: int, work: FloatArray) -> None:
    """``x <- (I - Q_c Q_c^T) x`` for the first ``count`` reflections: the null space of those rows."""
    for k in range(count):
        _reflect_one(x, k, work)
    for i in range(count):
        x[i] = 0.0
    for k in range(count - 1, -1, -1):
        _reflect_one(x, k, work)


@_jit
def _apply_pinv(y: FloatArray, constrained: IntArray, free: IntArray, out: FloatArray, work: FloatArray) -> None:
    """``out = J^+ y`` (7,) for ``y`` (6,) from the factorisation of the rows ordered [constrained, free]."""
    base, m = _F_INV_R[0], constrained.shape[0]
    for j in range(6):
        acc = 0.0
        for r in range(j + 1):
            acc += work[base + 6 * r + j] * y[constrained[r] if r < m else free[r - m]]
        out[j] = acc
    out[6] = 0.0
    for k in range(5, -1, -1):
        _reflect_one(out, k, work)


@_jit
def _command(
    scale: float,
    pullback: float,
    correct: bool,
    kp: FloatArray,
    free: IntArray,
    qdot_c: FloatArray,
    work: FloatArray,
    implicit: bool,
    constrained: IntArray,
) -> None:
    """Eqs. (10) and (5): ``qdot_c = J^# xdot_c + scale (I - J^# J) qdot_n`` with the free rows of
    ``xdot_c = v_d + K_p (pullback * e_hat) + scale * saturated`` clamped to the step-ahead limits, plus
    ``correction`` when ``correct``."""
    v_d, error_hat = work[_V_D[0] : _V_D[1]], work[_ERROR_HAT[0] : _ERROR_HAT[1]]
    saturated, task_velocity = work[_SATURATED[0] : _SATURATED[1]], work[_TASK_V[0] : _TASK_V[1]]
    lowest, highest = work[_LOWEST[0] : _LOWEST[1]], work[_HIGHEST[0] : _HIGHEST[1]]
    correction, null_projected = work[_CORRECTION[0] : _CORRECTION[1]], work[_NULL[0] : _NULL[1]]
    for r in range(6):
        task_velocity[r] = v_d[r] + kp[r] * error_hat[r] + scale * saturated[r]
    for j in range(free.shape[0]):
        a = free[j]
        value = v_d[a] + kp[a] * (error_hat[a] * pullback) + scale * saturated[a]
        value = min(max(value, lowest[j]), highest[j])
        task_velocity[a] = value + correction[j] if correct else value + 0.0
    if implicit:
        _apply_pinv(task_velocity, constrained, free, qdot_c, work)
    else:
        _matvec(work[_PINV[0] : _PINV[1]].reshape((7, 6)), task_velocity, qdot_c)
    for i in range(7):
        qdot_c[i] = qdot_c[i] + scale * null_projected[i]


@_jit
def _within_speed(qdot: FloatArray, velocity_limits: FloatArray) -> bool:
    for i in range(qdot.shape[0]):  # noqa: SIM110 (a loop: numba compiles no generator inside all())
        if abs(qdot[i]) > velocity_limits[i]:
            return False
    return True


@_jit
def _excess(
    q: FloatArray,
    qdot: FloatArray,
    t_next: float,
    chain: FloatArray,
    task: FloatArray,
    frame_t: FloatArray,
    free: IntArray,
    constrained: IntArray,
    tracking_tolerance: FloatArray,
    work: FloatArray,
) -> float:
    """Signed amount by which the exact next error leaves its bounds into ``excess`` (k,); returns the
    largest magnitude of that and of the amount by which a non-free axis leaves its tracking tolerance
    (6,) [m, rad]. Overwrites ``error`` in ``work``."""
    dt = task[13]
    candidate = work[_CANDIDATE[0] : _CANDIDATE[1]]
    for i in range(7):
        candidate[i] = q[i] + dt * qdot[i]
    task_error_into(cached_kinematics(candidate, chain, work), t_next, task, frame_t, work)
    error, excess = work[_ERROR[0] : _ERROR[1]], work[_EXCESS[0] : _EXCESS[1]]
    e_lo_next, e_hi_next = work[_E_LO_NEXT[0] : _E_LO_NEXT[1]], work[_E_HI_NEXT[0] : _E_HI_NEXT[1]]
    largest = 0.0
    for j in range(free.shape[0]):
        nxt = error[free[j]]
        excess[j] = nxt - min(max(nxt, e_lo_next[j]), e_hi_next[j])
        largest = max(largest, abs(excess[j]))
    for j in range(constrained.shape[0]):
        a = constrained[j]
        largest = max(largest, abs(error[a]) - tracking_tolerance[a])
    return largest


@_jit
def _step(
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
    work: FloatArray,
    qdot_c: FloatArray,
    error_out: FloatArray,
) -> tuple[float, float, bool, float]:
    """One control step into ``qdot_c`` (7,) and ``error_out`` (6,): returns ``(s, self_motion_scale,
    task_velocity_limited, predicted_violation)``; the bounds at ``s`` are left in ``e_lo``/``e_hi``."""
    velocity_limits = limits[0]
    kp, xbar_cap, dt, duration = gains[0], gains[1], task[13], task[10]
    k, m = free.shape[0], constrained.shape[0]

    entry = cached_kinematics(q, chain, work)
    s = task_error_into(entry, t, task, frame_t, work)
    error = work[_ERROR[0] : _ERROR[1]]
    error_out[:] = error
    v_d = work[_V_D[0] : _V_D[1]]  # desired velocity: along the line while the path runs
    moving = 0.0 <= t < duration
    for i in range(3):
        acc = 0.0
        if moving:
            for c in range(3):
                acc += frame_t[i, c] * (task[3 + c] / duration)
        v_d[i], v_d[3 + i] = acc, 0.0

    # Geometric Jacobian (world axes) rotated into the task frame, (6, 7).
    jac = work[_JAC[0] : _JAC[1]].reshape((6, 7))
    p, joint_positions, joint_axes = entry[7:10], entry[19:40].reshape((7, 3)), entry[40:61].reshape((7, 3))
    for i in range(7):
        wx, wy, wz = joint_axes[i, 0], joint_axes[i, 1], joint_axes[i, 2]
        rx, ry, rz = p[0] - joint_positions[i, 0], p[1] - joint_positions[i, 1], p[2] - joint_positions[i, 2]
        lin0, lin1, lin2 = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
        for r in range(3):
            jac[r, i] = 0.0 + frame_t[r, 0] * lin0 + frame_t[r, 1] * lin1 + frame_t[r, 2] * lin2
            jac[3 + r, i] = 0.0 + frame_t[r, 0] * wx + frame_t[r, 1] * wy + frame_t[r, 2] * wz

    t_next = t + dt
    e_lo, e_hi = work[_E_LO[0] : _E_LO[1]], work[_E_HI[0] : _E_HI[1]]
    e_lo_next, e_hi_next = work[_E_LO_NEXT[0] : _E_LO_NEXT[1]], work[_E_HI_NEXT[0] : _E_HI_NEXT[1]]
    error_bounds_into(s, task, caps, e_lo, e_hi)
    error_bounds_into(progress(t_next, duration), task, caps, e_lo_next, e_hi_next)

    # Eq. (12) with the bounds' inward motion taken off and the saturation shrunk to fit (safety.py); eq. (8);
    # the step-ahead limits of the free directions' command.
    xbar, error_hat = work[_XBAR[0] : _XBAR[1]], work[_ERROR_HAT[0] : _ERROR_HAT[1]]
    lowest, highest = work[_LOWEST[0] : _LOWEST[1]], work[_HIGHEST[0] : _HIGHEST[1]]
    error_hat[:] = error
    for j in range(k):
        a = free[j]
        kp_a, e = kp[a], error[a]
        rate_lo = max(0.0, (e_lo_next[j] - e_lo[j]) / dt)
        rate_hi = max(0.0, (e_hi[j] - e_hi_next[j]) / dt)
        xbar[j] = min(max(0.5 * (kp_a * (e_hi[j] - e_lo[j]) - rate_lo - rate_hi), 0.0), xbar_cap[a])
        lower_edge = (e_lo[j] + rate_lo / kp_a) - (-xbar[j]) / kp_a
        upper_edge = (e_hi[j] - rate_hi / kp_a) - xbar[j] / kp_a
        if lower_edge > upper_edge:
            lower_edge = upper_edge = 0.5 * (lower_edge + upper_edge)
        error_hat[a] = e - upper_edge if e > upper_edge else (e - lower_edge if e < lower_edge else 0.0)
        lowest[j] = v_d[a] + (e - e_hi_next[j]) / dt
        highest[j] = v_d[a] + (e - e_lo_next[j]) / dt

    # Eq. (9) self-motion in the free directions, saturated by eq. (11); the projectors of eqs. (9) and (5)
    # from one factorisation of the rows in the order [constrained, free] (see _factor).
    rows = work[_ROWS[0] : _ROWS[1]].reshape((6, 7))
    for r in range(m):
        rows[r, :] = jac[constrained[r]]
    for j in range(k):
        rows[m + j, :] = jac[free[j]]
    bound_all, bound_constrained = _factor(rows, m, work)
    implicit = bound_all >= SINGULAR_VALUE_THRESHOLD  # no damping: apply J^+ from the factorisation
    temp6, temp7 = work[_TEMP6[0] : _TEMP6[1]], work[_TEMP7[0] : _TEMP7[1]]
    temp7[:] = qdot_n
    if bound_constrained >= SINGULAR_VALUE_THRESHOLD:
        _project_out(temp7, m, work)
    else:  # J_A near a singularity: the explicit damped pseudo-inverse, as the reference
        jac_a = rows[:m]  # the constrained rows, still intact (_factor worked on a copy)
        pinv_a = work[_PINV_A[0] : _PINV_A[0] + 7 * m].reshape((7, m))
        _damped_pinv_into(jac_a, pinv_a, work)
        _matvec(jac_a, qdot_n, temp6[:m])
        _matvec(pinv_a, temp6[:m], temp7)
        for i in range(7):
            temp7[i] = qdot_n[i] - temp7[i]
    saturated = work[_SATURATED[0] : _SATURATED[1]]
    saturated[:] = 0.0
    for j in range(k):
        a = free[j]
        acc = 0.0
        for i in range(7):
            acc += jac[a, i] * temp7[i]
        saturated[a] = min(max(acc, -xbar[j]), xbar[j])

    null_projected = work[_NULL[0] : _NULL[1]]
    null_projected[:] = qdot_n
    if implicit:
        _project_out(null_projected, 6, work)
    else:
        pinv = work[_PINV[0] : _PINV[1]].reshape((7, 6))
        _damped_pinv_into(jac, pinv, work)
        _matvec(jac, qdot_n, temp6)
        _matvec(pinv, temp6, temp7)
        for i in range(7):
            null_projected[i] = qdot_n[i] - temp7[i]

    excess, correction = work[_EXCESS[0] : _EXCESS[1]], work[_CORRECTION[0] : _CORRECTION[1]]

    def feasible(qdot: FloatArray) -> bool:
        return _within_speed(qdot, velocity_limits) and (
            _excess(q, qdot, t_next, chain, task, frame_t, free, constrained, gains[2], work) <= CHECK_SLACK
        )

    def largest(vary_pullback: bool) -> float:
        """Largest self-motion scale (or, without self-motion, pull-back) in [0, 1], to 2^-10, whose command
        is feasible (it is at 0); leaves that command in ``qdot_c``."""
        low, high = 0.0, 1.0
        for _ in range(SCALE_BISECTION_STEPS):
            mid = 0.5 * (low + high)
            scale_, pullback = (0.0, mid) if vary_pullback else (mid, 1.0)
            _command(scale_, pullback, False, kp, free, qdot_c, work, implicit, constrained)
            if feasible(qdot_c):
                low = mid
            else:
                high = mid
        scale_, pullback = (0.0, low) if vary_pullback else (low, 1.0)
        _command(scale_, pullback, False, kp, free, qdot_c, work, implicit, constrained)
        return low

    scale, task_limited = 1.0, False
    _command(1.0, 1.0, False, kp, free, qdot_c, work, implicit, constrained)
    if not feasible(qdot_c):
        scale = 0.0
        _command(0.0, 1.0, False, kp, free, qdot_c, work, implicit, constrained)
        newton_pullback = 1.0
        if not _within_speed(qdot_c, velocity_limits):  # give up the free directions' pull-back first
            task_limited = True
            newton_pullback = 0.0
            _command(0.0, 0.0, False, kp, free, qdot_c, work, implicit, constrained)
            if not _within_speed(qdot_c, velocity_limits):
                newton_pullback = -1.0  # then slow everything
                worst = 0.0
                for i in range(7):
                    worst = max(worst, abs(qdot_c[i]) / velocity_limits[i])
                for i in range(7):
                    qdot_c[i] = qdot_c[i] / worst
            elif feasible(qdot_c):
                newton_pullback = -1.0
                largest(True)
        elif feasible(qdot_c):
            newton_pullback = -1.0
            scale = largest(False)
        if newton_pullback >= 0.0:  # curvature: Newton-correct the linearised step-ahead clamp
            correction[:] = 0.0
            candidate = work[_Q_NEXT[0] : _Q_NEXT[1]]
            for _ in range(NEWTON_CORRECTIONS):
                _excess(q, qdot_c, t_next, chain, task, frame_t, free, constrained, gains[2], work)
                for j in range(k):
                    correction[j] = correction[j] + excess[j] / dt
                _command(0.0, newton_pullback, True, kp, free, candidate, work, implicit, constrained)
                if not _within_speed(candidate, velocity_limits):
                    break
                qdot_c[:] = candidate
                if feasible(qdot_c):
                    break
    predicted = 0.0
    if scale != 1.0:
        predicted = _excess(q, qdot_c, t_next, chain, task, frame_t, free, constrained, gains[2], work)
    return s, scale, task_limited, predicted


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
    work: FloatArray,
) -> tuple[FloatArray, float, FloatArray, FloatArray, FloatArray, float, bool, float, NDArray[np.bool_]]:
    """The fields of the reference's ``ControlStep``: ``(qdot_c, s, error, bound_lower, bound_upper,
    self_motion_scale, task_velocity_limited, predicted_violation, at_limit)`` (``at_limit``: (7,) flags).
    ``work``: from :func:`workspace`."""
    qdot_c, error = np.empty(7), np.empty(6)
    packed = _borrow_packed(chain, limits, gains, task, frame_t, caps, free, constrained, work)
    s, scale, task_limited, predicted = _step(borrowed(q), t, borrowed(qdot_n), *packed, qdot_c, error)
    at_limit = np.empty(7, dtype=np.bool_)
    for i in range(7):
        q_next = q[i] + task[13] * qdot_c[i]
        at_limit[i] = q_next >= limits[2, i] or q_next <= limits[1, i]
    bound_lower, bound_upper = np.zeros(6), np.zeros(6)
    for j in range(free.shape[0]):
        bound_lower[free[j]] = -work[_E_HI[0] + j]
        bound_upper[free[j]] = -work[_E_LO[0] + j]
    return qdot_c, s, error, bound_lower, bound_upper, scale, task_limited, predicted, at_limit


@_jit
def _outside(
    q: FloatArray,
    t: float,
    chain: FloatArray,
    task: FloatArray,
    frame_t: FloatArray,
    caps: FloatArray,
    free: IntArray,
    constrained: IntArray,
    tracking_tolerance: FloatArray,
    tolerance: float,
    work: FloatArray,
) -> bool:
    """Whether a free-direction deviation at ``(q, t)`` lies outside its bounds, or a non-free one outside
    its ``tracking_tolerance`` (6,), by more than ``tolerance`` [m, rad]."""
    s = task_error_into(cached_kinematics(q, chain, work), t, task, frame_t, work)
    e_lo, e_hi = work[_MEASURE_LO[0] : _MEASURE_LO[1]], work[_MEASURE_HI[0] : _MEASURE_HI[1]]
    error_bounds_into(s, task, caps, e_lo, e_hi)
    for j in range(free.shape[0]):
        deviation = -work[_ERROR[0] + free[j]]
        if deviation > -e_lo[j] + tolerance or deviation < -e_hi[j] - tolerance:
            return True
    for j in range(constrained.shape[0]):
        a = constrained[j]
        if abs(work[_ERROR[0] + a]) > tracking_tolerance[a] + tolerance:
            return True
    return False


@_jit
def deviation_into(
    q: FloatArray,
    t: float,
    chain: FloatArray,
    task: FloatArray,
    frame_t: FloatArray,
    caps: FloatArray,
    free: IntArray,
    work: FloatArray,
    deviation: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
) -> FloatArray:
    """The reference's ``deviation`` into ``deviation``, ``lower``, ``upper`` (6,); returns the cached
    kinematics entry of ``q`` (see :func:`cached_kinematics`), a borrowed view of ``work``: for compiled
    callers only."""
    q_b, chain_b, task_b, frame_t_b = borrowed(q), borrowed(chain), borrowed(task), borrowed(frame_t)
    caps_b, free_b, scratch = borrowed(caps), borrowed(free), borrowed(work)
    entry = cached_kinematics(q_b, chain_b, scratch)
    s = task_error_into(entry, t, task_b, frame_t_b, scratch)
    e_lo, e_hi = scratch[_MEASURE_LO[0] : _MEASURE_LO[1]], scratch[_MEASURE_HI[0] : _MEASURE_HI[1]]
    error_bounds_into(s, task_b, caps_b, e_lo, e_hi)
    lower[:], upper[:] = 0.0, 0.0
    for i in range(6):
        deviation[i] = -scratch[_ERROR[0] + i]
    for j in range(free_b.shape[0]):
        lower[free_b[j]], upper[free_b[j]] = -e_hi[j], -e_lo[j]
    return entry


@_jit
def deviation(
    q: FloatArray,
    t: float,
    chain: FloatArray,
    task: FloatArray,
    frame_t: FloatArray,
    caps: FloatArray,
    free: IntArray,
    work: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Same as the reference's ``deviation``: ``(deviation, lower, upper)``, (6,) each."""
    result, lower, upper = np.empty(6), np.empty(6), np.empty(6)
    deviation_into(q, t, chain, task, frame_t, caps, free, work, result, lower, upper)
    return result, lower, upper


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
    work: FloatArray,
) -> tuple[FloatArray, FloatArray, int, int, bool, bool, float, bool]:
    """Up to ``steps`` control periods from control step ``first_step`` (time ``first_step * dt``) on the
    kinematic plant with ``qdot_n`` held.

    Returns ``(q, last qdot_c, steps done, 1-based joint at its limit or 0, bound or tracking tolerance
    exceeded by more than tolerance, stopped because the next step would leave them by more than tolerance,
    sum of self-motion scales, task velocity limited)``; stops before a step that would take a joint to its
    limit or a deviation out of its bounds or tracking tolerance, as the reference env loop does.
    """
    dt = task[13]
    q = q.copy()
    qdot, qdot_c, error = np.empty(7), np.zeros(7), np.empty(6)
    exceeded, limited, scale_sum = False, False, 0.0
    packed = _borrow_packed(chain, limits, gains, task, frame_t, caps, free, constrained, work)
    chain_b, _, gains_b, task_b, frame_t_b, caps_b, free_b, constrained_b, work_b = packed
    q_b, qdot_n_b = borrowed(q), borrowed(qdot_n)  # q: this function's own copy, returned at the end
    for k in range(first_step, first_step + steps):
        _, scale, task_limited, predicted = _step(q_b, k * dt, qdot_n_b, *packed, qdot, error)
        scale_sum += scale
        limited |= task_limited
        for i in range(7):
            q_next = q[i] + dt * qdot[i]
            if q_next >= limits[2, i] or q_next <= limits[1, i]:
                return q, qdot_c, k - first_step, i + 1, exceeded, False, scale_sum, limited
        if predicted > tolerance:
            return q, qdot_c, k - first_step, 0, exceeded, True, scale_sum, limited
        for i in range(7):
            q[i] = q[i] + dt * qdot[i]
        qdot_c[:] = qdot
        exceeded |= _outside(
            q_b, (k + 1) * dt, chain_b, task_b, frame_t_b, caps_b, free_b, constrained_b, gains_b[2], tolerance, work_b
        )
    return q, qdot_c, steps, 0, exceeded, False, scale_sum, limited


@_jit
def _solve_ik_into(
    chain: FloatArray,
    position: FloatArray,
    quat: FloatArray,
    seed: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    tolerance: float,
    max_iterations: int,
    work: FloatArray,
    q: FloatArray,
) -> tuple[bool, float]:
    """Newton iteration ``q <- q + J^# e`` from ``seed`` into ``q`` (7,): ``(found, last error norm)``."""
    q[:] = seed
    scratch, chain_b, position_b, quat_b = borrowed(work), borrowed(chain), borrowed(position), borrowed(quat)
    fk = scratch[_CACHE[0] : _CACHE[0] + FK_SIZE]  # the kinematics cache is not used here
    p, rotation = fk[_FK_P : _FK_P + 3], fk[_FK_R : _FK_R + 9]
    joint_positions, joint_axes = fk[_FK_JP : _FK_JP + 21].reshape((7, 3)), fk[_FK_JA : _FK_JA + 21].reshape((7, 3))
    jac, pinv = scratch[_JAC[0] : _JAC[1]].reshape((6, 7)), scratch[_PINV[0] : _PINV[1]].reshape((7, 6))
    error = scratch[_ERROR[0] : _ERROR[1]]
    actual, step = scratch[_QUAT[0] : _QUAT[1]], scratch[_TEMP7[0] : _TEMP7[1]]
    rows, no_rows = np.arange(6), np.empty(0, dtype=np.int64)
    norm = np.inf
    for _ in range(max_iterations):
        _chain(q, chain_b, fk)
        for i in range(3):
            error[i] = position_b[i] - p[i]
        quat_into(rotation, actual)
        _rotation_error_into(quat_b, actual, error[3:])
        norm = np.sqrt(_dot(error, error))
        if norm < tolerance:
            return bool(np.all(q > lower) and np.all(q < upper)), norm
        _tcp_jacobian_into(p, joint_positions, joint_axes, jac)
        if _factor(jac, 6, scratch)[0] >= SINGULAR_VALUE_THRESHOLD:
            _apply_pinv(error, rows, no_rows, step, scratch)
        else:
            _damped_pinv_into(jac, pinv, scratch)
            _matvec(pinv, error, step)
        for i in range(7):
            q[i] = q[i] + step[i]
    return False, norm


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
    q = np.empty(7)
    found, norm = _solve_ik_into(
        chain, position, quat, seed, lower, upper, tolerance, max_iterations, np.empty(WORKSPACE_SIZE), q
    )
    return found, q, norm


@_jit
def solve_ik_batch(
    chain: FloatArray,
    position: FloatArray,
    quat: FloatArray,
    seeds: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    tolerance: float,
    max_iterations: int,
) -> tuple[NDArray[np.bool_], FloatArray]:
    """:func:`solve_ik` from each row of ``seeds`` (n, 7): ``(found (n,), q (n, 7))``."""
    work = np.empty(WORKSPACE_SIZE)
    found, solutions = np.zeros(seeds.shape[0], dtype=np.bool_), np.empty_like(seeds)
    for row in range(seeds.shape[0]):
        found[row] = _solve_ik_into(
            chain, position, quat, seeds[row], lower, upper, tolerance, max_iterations, work, solutions[row]
        )[0]
    return found, solutions
