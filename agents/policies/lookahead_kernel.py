"""The lookahead's numbers, compiled: joint margins, their soft minimum, and the one-dimensional rule's slope
along the Jacobian's null vector (:mod:`agents.policies.lookahead`), for one env or many in one call threaded over the
envs. :class:`agents.policies.lookahead.LookaheadPolicy` and :class:`agents.policies.lookahead.LookaheadBatch` both
call these, so the single policy and the batch give the same actions.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.jit import jit, jit_parallel
from bfr_gym.robot.chain import forward_kinematics, tcp_jacobian
from bfr_gym.robot.ik import follow_poses_kernel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@jit
def joint_margins(configurations: FloatArray, lower: FloatArray, upper: FloatArray) -> FloatArray:
    """Per joint margin of each configuration (k, 7) [rad]: 1 at mid-range, 0 at a limit, negative beyond."""
    half_range = 0.5 * (upper - lower)
    margins: FloatArray = np.minimum(configurations - lower, upper - configurations) / half_range
    return margins


@jit
def soft_minimum(margins: FloatArray, temperature: float) -> float:
    """``-T log Σ exp(-m / T)`` over all entries of ``margins`` (k, 7): a smooth minimum, ``T`` its softness."""
    terms = np.exp(-margins.ravel() / temperature)
    return -temperature * math.log(_pairwise_sum(terms))


#: Most terms :func:`soft_minimum` sums (numpy's pairwise sum splits longer arrays, which this does not copy).
MAX_TERMS = 128


@jit
def _pairwise_sum(values: FloatArray) -> float:
    """``values`` (at most :data:`MAX_TERMS`) summed in numpy's order (8 accumulators, then pairwise): the
    lookahead was first written with numpy, and its measured results hold to the bit only so."""
    count = values.shape[0]
    if count > MAX_TERMS:
        raise ValueError("soft_minimum takes at most MAX_TERMS margins")
    total: float = 0.0
    if count < 8:
        for value in values:
            total += value
        return total
    partial = values[:8].copy()
    i = 8
    while i < count - count % 8:
        partial += values[i : i + 8]
        i += 8
    first, second = (
        (partial[0] + partial[1]) + (partial[2] + partial[3]),
        (partial[4] + partial[5]) + (partial[6] + partial[7]),
    )
    total = float(first + second)
    for rest in range(i, count):
        total += values[rest]
    return total


@jit
def null_vector(q: FloatArray, chain: FloatArray) -> FloatArray:
    """Unit vector (7,) spanning the null space of the TCP Jacobian at ``q`` [rad] (its last right-singular
    vector; its sign does not matter: the slope along it changes sign with it)."""
    p, _, joint_positions, joint_axes = forward_kinematics(q, chain)
    vector: FloatArray = np.linalg.svd(tcp_jacobian(p, joint_positions, joint_axes))[2][-1].copy()
    return vector


@jit
def slope_into(
    q: FloatArray,
    chain: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    positions: FloatArray,
    quats: FloatArray,
    probe: float,
    iterations: int,
    temperature: float,
    margins: FloatArray,
    direction: FloatArray,
) -> float:
    """The one-dimensional rule at ``q`` (7,) [rad]: ``dm/dσ`` [1/rad], the central difference (``±probe`` [rad])
    along the null vector of the soft-minimum margin of the configurations that the poses ``positions`` (k, 3)
    [m], ``quats`` (k, 4) take the arm to from there without self-motion (``iterations`` Newton steps each).
    The mean margins of the two probes go into ``margins`` (k, 7), the null vector into ``direction`` (7,)."""
    direction[:] = null_vector(q, chain)
    plus = joint_margins(follow_poses_kernel(chain, positions, quats, q + probe * direction, iterations), lower, upper)
    minus = joint_margins(follow_poses_kernel(chain, positions, quats, q - probe * direction, iterations), lower, upper)
    margins[:] = 0.5 * (plus + minus)
    return (soft_minimum(plus, temperature) - soft_minimum(minus, temperature)) / (2.0 * probe)


@jit_parallel
def slope_batch(
    q: FloatArray,
    chain: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    positions: FloatArray,
    quats: FloatArray,
    counts: IntArray,
    probe: float,
    iterations: int,
    temperature: float,
    margins: FloatArray,
    directions: FloatArray,
    slopes: FloatArray,
) -> None:
    """:func:`slope_into` for each of ``n`` envs, in parallel: ``q`` (n, 7), env ``i``'s first ``counts[i]``
    poses of ``positions`` (n, h, 3) and ``quats`` (n, h, 4), into ``margins`` (n, h, 7) (rows past the count
    are left as they were), ``directions`` (n, 7) and ``slopes`` (n,)."""
    for i in numba.prange(q.shape[0]):
        k = counts[i]
        slopes[i] = slope_into(
            q[i], chain, lower, upper, positions[i, :k], quats[i, :k], probe, iterations, temperature,
            margins[i, :k], directions[i],
        )  # fmt: skip
