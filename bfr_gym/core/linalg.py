"""Damped least-squares pseudo-inverse: numpy (any shape) and compiled (the control step's, by Householder QR).

The compiled functions work in scratch memory at the start of a kernel's work array (:data:`SCRATCH_SIZE`
entries, named by :data:`_LAYOUT`), so that they allocate nothing; callers put their own fields after it.
Differences from the numpy version in *how*, not *what*: one Householder QR of ``rows^T`` serves both
pseudo-inverses of a control step (the first reflections of ``[J_A; J_F]^T`` are ``J_A^T``'s own), and
projectors and ``J^+`` are applied to vectors as reflections (as accurate as an SVD, error ~ cond(J) eps);
the smallest singular value, needed only to decide on damping, is bounded below by ``1 / ||R^-1||_F`` and
computed exactly (Jacobi eigenvalues) only when that bound falls under the threshold; with damping,
``J^T (J J^T + lambda^2 I)^-1`` is the QR pseudo-inverse of ``[J, lambda I]``. Small loops instead of BLAS:
numba's matrix product would need SciPy, and these matrices are at most 6 x 13.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.jit import jit

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Smallest singular value below which damping starts [m/rad or rad/rad, the Jacobian's units].
SINGULAR_VALUE_THRESHOLD = 0.02
#: Damping at an exact singularity, in the same units.
MAX_DAMPING = 0.05


def damped_pseudo_inverse(
    matrix: FloatArray,
    threshold: float = SINGULAR_VALUE_THRESHOLD,
    max_damping: float = MAX_DAMPING,
) -> FloatArray:
    """Pseudo-inverse with damping that is zero away from singularities (Maciejewski & Klein).

    ``A^# = V diag(sigma_i / (sigma_i^2 + lambda^2)) U^T`` with
    ``lambda^2 = max_damping^2 (1 - (sigma_min / threshold)^2)`` when ``sigma_min < threshold`` and
    ``lambda = 0`` otherwise. Away from singularities it is the exact Moore-Penrose inverse, so
    ``A A^# = I``; near them the joint velocities stay bounded by ``|x| / (2 lambda)``. Never NaN for
    finite input.

    Args:
        matrix: Any ``(m, n)`` matrix, here a Jacobian (rows: task directions; columns: joints).
        threshold: ``sigma_min`` at which damping starts, > 0.
        max_damping: ``lambda`` at ``sigma_min = 0``, > 0.

    Returns:
        The ``(n, m)`` damped pseudo-inverse.
    """
    if matrix.shape[0] == 0:
        return np.zeros((matrix.shape[1], 0))
    u, sigma, vt = np.linalg.svd(matrix, full_matrices=False)
    sigma_min = sigma[-1]
    damping_sq = 0.0
    if sigma_min < threshold:
        damping_sq = max_damping**2 * (1.0 - (sigma_min / threshold) ** 2)
    inverse_sigma = sigma / (sigma**2 + damping_sq) if damping_sq > 0.0 else 1.0 / sigma
    result: FloatArray = (vt.T * inverse_sigma) @ u.T
    return result


# Scratch of the compiled functions at the start of a work array: the explicit QR (up to (6, 13), [J, lambda I]
# when damped) and the control step's factorisation of its reordered rows (6, 7).
_LAYOUT = (("qr_a", 78), ("qr_v", 78), ("qr_inv_r", 36), ("qr_q", 78), ("f_r", 42), ("f_v", 42), ("f_inv_r", 36))
_OFFSETS = {}
_offset = 0
for _name, _size in _LAYOUT:
    _OFFSETS[_name] = (_offset, _offset + _size)
    _offset += _size
#: Entries of a work array the compiled functions use, from its start.
SCRATCH_SIZE = _offset
# Compile-time constants (numba freezes module-level tuples of ints).
_QR_A, _QR_V, _QR_INV_R, _QR_Q = (_OFFSETS[n] for n in ("qr_a", "qr_v", "qr_inv_r", "qr_q"))
_F_R, _F_V, _F_INV_R = (_OFFSETS[n] for n in ("f_r", "f_v", "f_inv_r"))

@jit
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


@jit
def dot(x: FloatArray, y: FloatArray) -> float:
    acc = 0.0
    for i in range(x.shape[0]):
        acc += x[i] * y[i]
    return acc


@jit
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


@jit
def _householder_pinv(jac: FloatArray) -> tuple[FloatArray, float]:
    """Moore-Penrose inverse of a full-row-rank (m, n) ``jac`` (m <= 6, n <= 13) and a lower bound of its
    smallest singular value, in new arrays (see :func:`_qr_pinv_into`)."""
    out = np.empty((jac.shape[1], jac.shape[0]))
    bound = qr_pinv_into(jac, out, np.empty(SCRATCH_SIZE))
    return out, bound


@jit
def compiled_damped_pseudo_inverse(jac: FloatArray) -> FloatArray:
    """Same matrix as :func:`damped_pseudo_inverse` for an (m, n) ``jac``, m <= 6, m <= n <= 13."""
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


@jit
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


@jit
def qr_pinv_into(jac: FloatArray, out: FloatArray, work: FloatArray) -> float:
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


@jit
def damped_pinv_into(jac: FloatArray, out: FloatArray, work: FloatArray) -> None:
    """:func:`compiled_damped_pseudo_inverse` into ``out``; allocates only near a singularity (damping needed)."""
    if jac.shape[0] == 0:
        return
    if qr_pinv_into(jac, out, work) < SINGULAR_VALUE_THRESHOLD:
        out[:, :] = compiled_damped_pseudo_inverse(jac.copy())


@jit
def matvec(a: FloatArray, x: FloatArray, out: FloatArray) -> None:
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
# (damping needed) the explicit damped matrices are used instead.


@jit
def factor(rows: FloatArray, m: int, work: FloatArray) -> tuple[float, float]:
    """:func:`_householder_qr` of the step's reordered rows (6, 7) into ``work``'s factorisation buffers;
    returns the singular-value bounds of ``rows`` and of its first ``m`` (constrained) rows."""
    a = work[_F_R[0] : _F_R[1]].reshape((7, 6))
    v = work[_F_V[0] : _F_V[1]].reshape((6, 7))
    inv_r = work[_F_INV_R[0] : _F_INV_R[1]].reshape((6, 6))
    return _householder_qr(rows, m, a, v, inv_r)


@jit
def _reflect_one(x: FloatArray, k: int, work: FloatArray) -> None:
    """Apply Householder reflection ``k`` of the factorisation to ``x`` (7,) (flat indexing: no views)."""
    base = _F_V[0] + 7 * k
    projection = 0.0
    for i in range(k, 7):
        projection += work[base + i] * x[i]
    for i in range(k, 7):
        x[i] -= 2.0 * projection * work[base + i]


@jit
def project_out(x: FloatArray, count: int, work: FloatArray) -> None:
    """``x <- (I - Q_c Q_c^T) x`` for the first ``count`` reflections: the null space of those rows."""
    for k in range(count):
        _reflect_one(x, k, work)
    for i in range(count):
        x[i] = 0.0
    for k in range(count - 1, -1, -1):
        _reflect_one(x, k, work)


@jit
def apply_pinv(y: FloatArray, constrained: IntArray, free: IntArray, out: FloatArray, work: FloatArray) -> None:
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
