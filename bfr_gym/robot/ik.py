"""Inverse kinematics by damped Newton iterations: start configurations on a chosen null-space branch."""

from __future__ import annotations

from typing import NoReturn

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bfr_gym.control import fast
from bfr_gym.control.linalg import damped_pseudo_inverse
from bfr_gym.control.rotations import quat_from_matrix, quat_log
from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.kinematics import Kinematics
from bfr_gym.robot.lwr4 import FLANGE_OFFSET
from bfr_gym.validation import finite_array

FloatArray = NDArray[np.float64]


def rotation_error(desired: FloatArray, actual: FloatArray) -> FloatArray:
    """Rotation vector of ``desired @ actual.T`` [rad], shape (3,): ``2 log(Q_d Q^-1)`` for matrices."""
    return 2.0 * quat_log(quat_from_matrix(desired @ actual.T))


def solve_ik(
    kinematics: Kinematics,
    position: ArrayLike,
    rotation: ArrayLike,
    seed: ArrayLike,
    tolerance: float = 1e-10,
    max_iterations: int = 200,
    fast_path: bool = True,
) -> FloatArray:
    """Configuration whose frame pose is ``(position, rotation)``, found from ``seed``.

    Newton steps ``dq = J^# e`` stay on the seed's null-space branch; the result is within the joint limits.

    Args:
        kinematics: Robot kinematics (its cache is left at the solution).
        position: Target position [m], shape (3,).
        rotation: Target rotation (world from frame), shape (3, 3).
        seed: Start configuration [rad], shape (7,).
        tolerance: Largest accepted pose error norm [m, rad].
        max_iterations: Newton steps before giving up.
        fast_path: Run the iteration compiled (:func:`bfr_gym.control.fast.solve_ik`); False runs this
            module's reference loop on pinocchio.

    Returns:
        ``q`` [rad], shape (7,).

    Raises:
        ConfigurationError: if no solution within the joint limits is found from this seed.
    """
    target_p = finite_array("position", position, (3,))
    target_r = finite_array("rotation", rotation, (3, 3))
    start = finite_array("seed", seed, (7,))
    q = start.copy()
    lower, upper = kinematics.position_limits()
    if fast_path:  # the same iteration, compiled
        found, q, error_norm = fast.solve_ik(
            _chain(kinematics), target_p, quat_from_matrix(target_r), start, lower, upper, tolerance, max_iterations
        )
        if found:
            kinematics.update(q)
            return q
        return _no_solution(start, error_norm)
    error_norm = np.inf
    for _ in range(max_iterations):
        kinematics.update(q)
        error = np.concatenate([target_p - kinematics.position(), rotation_error(target_r, kinematics.rotation())])
        error_norm = float(np.linalg.norm(error))
        if error_norm < tolerance:
            if np.all(q > lower) and np.all(q < upper):
                return q
            break
        q = q + damped_pseudo_inverse(kinematics.jacobian()) @ error
    return _no_solution(start, error_norm)


def solve_ik_batch(
    kinematics: Kinematics,
    position: ArrayLike,
    rotation: ArrayLike,
    seeds: ArrayLike,
    tolerance: float = 1e-10,
    max_iterations: int = 200,
) -> list[FloatArray | None]:
    """:func:`solve_ik` from each of ``seeds`` (n, 7) [rad] in one compiled call: per seed the solution,
    or None where that seed finds none within the joint limits (``kinematics``' cache is not touched)."""
    target_p = finite_array("position", position, (3,))
    target_r = finite_array("rotation", rotation, (3, 3))
    rows = np.atleast_2d(np.asarray(seeds, dtype=float))
    starts = finite_array("seeds", rows, (rows.shape[0], 7))
    lower, upper = kinematics.position_limits()
    found, solutions = fast.solve_ik_batch(
        _chain(kinematics), target_p, quat_from_matrix(target_r), starts, lower, upper, tolerance, max_iterations
    )
    return [q if ok else None for ok, q in zip(found, solutions, strict=True)]


def _chain(kinematics: Kinematics) -> FloatArray:
    """The compiled kernels' chain for ``kinematics``' frame (flange or TCP)."""
    return fast.chain(FLANGE_OFFSET + (kinematics.tool_length if kinematics.frame == "tcp" else 0.0))


def _no_solution(seed: FloatArray, error_norm: float) -> NoReturn:
    raise ConfigurationError(
        f"no inverse-kinematics solution within the joint limits from seed {np.round(seed, 3).tolist()} "
        f"(pose error {error_norm:.2e}); the pose may be unreachable"
    )


def solve_ik_from_any(
    kinematics: Kinematics, position: ArrayLike, rotation: ArrayLike, seeds: ArrayLike, max_iterations: int = 60
) -> FloatArray:
    """First :func:`solve_ik` solution over ``seeds`` (n, 7) [rad], tried in order.

    Raises:
        ConfigurationError: if no seed leads to a solution within the joint limits.
    """
    seed_rows = np.atleast_2d(np.asarray(seeds, dtype=float))
    for seed in seed_rows:
        try:
            return solve_ik(kinematics, position, rotation, seed, max_iterations=max_iterations)
        except ConfigurationError:
            continue
    raise ConfigurationError(
        f"pose at {np.round(np.asarray(position, dtype=float), 3).tolist()} is unreachable within the joint "
        f"limits from {len(seed_rows)} seeds"
    )
