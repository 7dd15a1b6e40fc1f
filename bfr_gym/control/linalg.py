"""Damped least-squares pseudo-inverse used for every ``J^#`` of the controller."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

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
