"""Inverse kinematics by damped Newton iterations: start configurations on a chosen null-space branch."""

from __future__ import annotations

from typing import NoReturn

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bfr_gym.core.jit import borrowed, jit
from bfr_gym.core.linalg import (
    SCRATCH_SIZE,
    SINGULAR_VALUE_THRESHOLD,
    apply_pinv,
    damped_pinv_into,
    damped_pseudo_inverse,
    dot,
    factor,
    matvec,
)
from bfr_gym.core.rotations import quat_from_matrix, quat_into, quat_log, rotation_error_into
from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.chain import FK_JA, FK_JP, FK_P, FK_R, FK_SIZE, chain_into, compiled_robot, tcp_jacobian_into
from bfr_gym.robot.kinematics import Kinematics
from bfr_gym.validation import finite_array

FloatArray = NDArray[np.float64]
# The compiled iteration's scratch after the linear algebra's: kinematics, J, J^#, error, quaternion, step.
_FK = (SCRATCH_SIZE, SCRATCH_SIZE + FK_SIZE)
_JAC = (_FK[1], _FK[1] + 42)
_PINV = (_JAC[1], _JAC[1] + 42)
_ERROR = (_PINV[1], _PINV[1] + 6)
_QUAT = (_ERROR[1], _ERROR[1] + 4)
_STEP = (_QUAT[1], _QUAT[1] + 7)
IK_WORK_SIZE = _STEP[1]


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
        fast_path: Run the iteration compiled (:func:`_solve_ik_compiled`); False runs this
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
        found, q, error_norm = _solve_ik_compiled(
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
    found, solutions = _solve_ik_batch_compiled(
        _chain(kinematics), target_p, quat_from_matrix(target_r), starts, lower, upper, tolerance, max_iterations
    )
    return [q if ok else None for ok, q in zip(found, solutions, strict=True)]


def follow_poses(
    kinematics: Kinematics, positions: ArrayLike, quats: ArrayLike, start: ArrayLike, max_iterations: int = 8
) -> FloatArray:
    """Configurations (k, 7) [rad] at each of ``k`` poses in turn, each found by Newton steps from the one
    before (the first from ``start`` (7,)): where a path of those poses takes the arm when it adds no
    self-motion (the steps are minimum-norm). Joint limits are not applied, so a configuration may lie
    beyond them; that is what this is for (predicting that a joint will run out of range).

    Args:
        kinematics: Robot kinematics (the frame's chain; its cache is not touched).
        positions: Frame positions [m], (k, 3).
        quats: Frame orientations (w, x, y, z), (k, 4).
        start: Configuration to start from [rad], (7,).
        max_iterations: Newton steps per pose at most (fewer once the pose error is below 1e-9).
    """
    targets_p = np.asarray(positions, dtype=float).reshape(-1, 3)
    targets_q = np.asarray(quats, dtype=float).reshape(-1, 4)
    return follow_poses_kernel(
        _chain(kinematics), targets_p, targets_q, finite_array("start", start, (7,)), max_iterations
    )


@jit
def follow_poses_kernel(
    chain: FloatArray, positions: FloatArray, quats: FloatArray, start: FloatArray, max_iterations: int
) -> FloatArray:
    """:func:`follow_poses` in compiled code, on a compiled chain (:func:`bfr_gym.robot.chain.compiled_chain`)."""
    work, out = np.empty(IK_WORK_SIZE), np.empty((positions.shape[0], 7))
    unlimited = np.full(7, np.inf)
    seed = start.copy()
    for k in range(positions.shape[0]):
        solve_ik_into(chain, positions[k], quats[k], seed, -unlimited, unlimited, 1e-9, max_iterations, work, out[k])
        seed[:] = out[k]
    return out


def _chain(kinematics: Kinematics) -> FloatArray:
    """The compiled kernels' chain for ``kinematics``' frame (flange or TCP)."""
    return compiled_robot(kinematics).chain


class CompiledIK:
    """:func:`solve_ik_batch` and :func:`solve_ik_from_any`'s test for one robot, without their argument checks
    and set-up per call: for samplers that try thousands of poses (RandomLine's reset), where those cost more
    than the iterations. The same compiled iteration, so the same solutions.

    Args:
        kinematics: Robot kinematics (its frame's chain and joint limits are read once).
    """

    def __init__(self, kinematics: Kinematics) -> None:
        self._chain = _chain(kinematics)
        self._lower, self._upper = kinematics.position_limits()

    def batch(
        self, position: FloatArray, quat: FloatArray, seeds: FloatArray, max_iterations: int, tolerance: float = 1e-10
    ) -> tuple[NDArray[np.bool_], FloatArray]:
        """``(found (n,), q (n, 7))`` from each of ``seeds`` (n, 7) [rad] for the pose ``position`` (3,) [m],
        ``quat`` (4,) (w, x, y, z): :func:`solve_ik_batch`'s results."""
        return _solve_ik_batch_compiled(
            self._chain, position, quat, seeds, self._lower, self._upper, tolerance, max_iterations
        )

    def reachable_from_any(
        self, position: FloatArray, quat: FloatArray, seeds: FloatArray, max_iterations: int, tolerance: float = 1e-10
    ) -> bool:
        """Whether :func:`solve_ik_from_any` finds a solution from ``seeds`` (n, 7), tried in order."""
        return bool(
            _reachable_compiled(self._chain, position, quat, seeds, self._lower, self._upper, tolerance, max_iterations)
        )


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


@jit
def solve_ik_into(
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
    fk = scratch[_FK[0] : _FK[1]]
    p, rotation = fk[FK_P : FK_P + 3], fk[FK_R : FK_R + 9]
    joint_positions, joint_axes = fk[FK_JP : FK_JP + 21].reshape((7, 3)), fk[FK_JA : FK_JA + 21].reshape((7, 3))
    jac, pinv = scratch[_JAC[0] : _JAC[1]].reshape((6, 7)), scratch[_PINV[0] : _PINV[1]].reshape((7, 6))
    error = scratch[_ERROR[0] : _ERROR[1]]
    actual, step = scratch[_QUAT[0] : _QUAT[1]], scratch[_STEP[0] : _STEP[1]]
    rows, no_rows = np.arange(6), np.empty(0, dtype=np.int64)
    norm = np.inf
    for _ in range(max_iterations):
        chain_into(q, chain_b, fk)
        for i in range(3):
            error[i] = position_b[i] - p[i]
        quat_into(rotation, actual)
        rotation_error_into(quat_b, actual, error[3:])
        norm = np.sqrt(dot(error, error))
        if norm < tolerance:
            return bool(np.all(q > lower) and np.all(q < upper)), norm
        tcp_jacobian_into(p, joint_positions, joint_axes, jac)
        if factor(jac, 6, scratch)[0] >= SINGULAR_VALUE_THRESHOLD:
            apply_pinv(error, rows, no_rows, step, scratch)
        else:
            damped_pinv_into(jac, pinv, scratch)
            matvec(pinv, error, step)
        for i in range(7):
            q[i] = q[i] + step[i]
    return False, norm


@jit
def _solve_ik_compiled(
    chain: FloatArray,
    position: FloatArray,
    quat: FloatArray,
    seed: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    tolerance: float,
    max_iterations: int,
) -> tuple[bool, FloatArray, float]:
    """Same Newton iteration as :func:`solve_ik`: ``(found, q, last error norm)``."""
    q = np.empty(7)
    found, norm = solve_ik_into(
        chain, position, quat, seed, lower, upper, tolerance, max_iterations, np.empty(IK_WORK_SIZE), q
    )
    return found, q, norm


@jit
def _solve_ik_batch_compiled(
    chain: FloatArray,
    position: FloatArray,
    quat: FloatArray,
    seeds: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    tolerance: float,
    max_iterations: int,
) -> tuple[NDArray[np.bool_], FloatArray]:
    """:func:`_solve_ik_compiled` from each row of ``seeds`` (n, 7): ``(found (n,), q (n, 7))``."""
    work = np.empty(IK_WORK_SIZE)
    found, solutions = np.zeros(seeds.shape[0], dtype=np.bool_), np.empty_like(seeds)
    for row in range(seeds.shape[0]):
        found[row] = solve_ik_into(
            chain, position, quat, seeds[row], lower, upper, tolerance, max_iterations, work, solutions[row]
        )[0]
    return found, solutions


@jit
def _reachable_compiled(
    chain: FloatArray,
    position: FloatArray,
    quat: FloatArray,
    seeds: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    tolerance: float,
    max_iterations: int,
) -> bool:
    """Whether :func:`_solve_ik_compiled` succeeds from any row of ``seeds`` (n, 7), tried in order."""
    work, q = np.empty(IK_WORK_SIZE), np.empty(7)
    for row in range(seeds.shape[0]):
        if solve_ik_into(chain, position, quat, seeds[row], lower, upper, tolerance, max_iterations, work, q)[0]:
            return True
    return False
