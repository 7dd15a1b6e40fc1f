"""The damped pseudo-inverse: exact away from singularities, finite and bounded at them."""

import numpy as np
import pytest

from bfr_gym.core.linalg import (
    MAX_DAMPING,
    SINGULAR_VALUE_THRESHOLD,
    compiled_damped_pseudo_inverse,
    damped_pseudo_inverse,
)
from tests.control.support import random_configurations, shared_kinematics, smallest_singular_value


def test_equals_numpy_pinv_away_from_singularities():
    kin = shared_kinematics()
    checked = 0
    for q in random_configurations(60, seed=21):
        if smallest_singular_value(kin, q) < 2 * SINGULAR_VALUE_THRESHOLD:
            continue
        jacobian = kin.jacobian()
        np.testing.assert_allclose(damped_pseudo_inverse(jacobian), np.linalg.pinv(jacobian), atol=1e-10)
        np.testing.assert_allclose(jacobian @ damped_pseudo_inverse(jacobian), np.eye(6), atol=1e-10)
        for rows in ([0, 1, 2], [3, 4, 5], [0, 2, 3, 4, 5]):  # the J_A of some free-axis subsets
            sub = jacobian[rows]
            np.testing.assert_allclose(damped_pseudo_inverse(sub), np.linalg.pinv(sub), atol=1e-10)
        checked += 1
    assert checked > 30


@pytest.mark.parametrize("shape", [(6, 7), (3, 7), (7, 7), (8, 7)])
def test_equals_numpy_pinv_for_well_conditioned_matrices(shape):
    rng = np.random.default_rng(sum(shape))
    u, _, vt = np.linalg.svd(rng.normal(size=shape), full_matrices=False)
    matrix = (u * rng.uniform(0.1, 3.0, size=u.shape[1])) @ vt
    np.testing.assert_allclose(damped_pseudo_inverse(matrix), np.linalg.pinv(matrix), atol=1e-12)


def test_no_rows_gives_an_empty_inverse():
    result = damped_pseudo_inverse(np.zeros((0, 7)))
    assert result.shape == (7, 0)


def dls(matrix: np.ndarray, damping: float) -> np.ndarray:
    """Damped least squares ``A^T (A A^T + lambda^2 I)^-1``: the same operator for a wide matrix."""
    result: np.ndarray = matrix.T @ np.linalg.inv(matrix @ matrix.T + damping**2 * np.eye(matrix.shape[0]))
    return result


@pytest.mark.parametrize("q", [np.zeros(7), np.array([0.3, 0.5, -0.2, 0.0, 0.7, 0.4, 0.1])])
def test_finite_bounded_and_fully_damped_at_an_exact_singularity(q):
    """q = 0 (upright) and a stretched elbow (q4 = 0) are singular."""
    kin = shared_kinematics()
    kin.update(q)
    jacobian = kin.jacobian()
    assert np.linalg.svd(jacobian, compute_uv=False)[-1] < 1e-12
    inverse = damped_pseudo_inverse(jacobian)
    assert np.all(np.isfinite(inverse))
    # ||A^#|| <= 1 / (2 lambda): joint speeds stay bounded however the task velocity points.
    assert np.linalg.norm(inverse, 2) <= 1.0 / (2.0 * MAX_DAMPING) + 1e-9
    np.testing.assert_allclose(inverse, dls(jacobian, MAX_DAMPING), atol=1e-9)


def test_zero_matrix_gives_zero_not_nan():
    np.testing.assert_array_equal(damped_pseudo_inverse(np.zeros((6, 7))), np.zeros((7, 6)))


def test_damping_grows_continuously_below_the_threshold():
    u, _, vt = np.linalg.svd(np.random.default_rng(3).normal(size=(6, 7)), full_matrices=False)
    previous = None
    for sigma_min in (SINGULAR_VALUE_THRESHOLD * (1 + 1e-9), SINGULAR_VALUE_THRESHOLD * (1 - 1e-9)):
        sigma = np.array([2.0, 1.5, 1.0, 0.5, 0.2, sigma_min])
        inverse = damped_pseudo_inverse((u * sigma) @ vt)
        if previous is not None:
            np.testing.assert_allclose(inverse, previous, rtol=1e-6)
        previous = inverse
    for sigma_min in (0.015, 0.01, 0.001, 0.0):
        sigma = np.array([2.0, 1.5, 1.0, 0.5, 0.2, sigma_min])
        damping_sq = MAX_DAMPING**2 * (1.0 - (sigma_min / SINGULAR_VALUE_THRESHOLD) ** 2)
        np.testing.assert_allclose(damped_pseudo_inverse((u * sigma) @ vt), dls((u * sigma) @ vt, damping_sq**0.5))


def test_bounded_joint_velocity_near_singularities():
    kin = shared_kinematics()
    rng = np.random.default_rng(4)
    for q4 in (0.0, 1e-6, 1e-3, 1e-2):
        q = np.array([0.1, 0.6, 0.2, q4, -0.3, 0.5, 0.0])
        kin.update(q)
        xdot = rng.normal(size=6)
        qdot = damped_pseudo_inverse(kin.jacobian()) @ xdot
        assert np.all(np.isfinite(qdot))
        assert np.linalg.norm(qdot) <= np.linalg.norm(xdot) / (2.0 * MAX_DAMPING) + 1e-9


def test_compiled_equals_numpy_also_at_singularities():
    kinematics = shared_kinematics()
    configurations = [*random_configurations(50, seed=2), np.zeros(7), np.array([0, 0, 0, 0.3, 0, 0, 0])]
    for q in configurations:
        kinematics.update(q)
        jacobian = kinematics.jacobian()
        for rows in (jacobian, jacobian[[1]], jacobian[[0, 2, 4]], jacobian[:0]):
            expected = damped_pseudo_inverse(rows)
            np.testing.assert_allclose(compiled_damped_pseudo_inverse(np.ascontiguousarray(rows)), expected, atol=1e-10)
