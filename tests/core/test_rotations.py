"""Quaternion helpers against pinocchio."""

import numpy as np
import pinocchio as pin
import pytest

from bfr_gym.core.rotations import (
    matrix_from_quat,
    quat_conjugate,
    quat_exp,
    quat_from_matrix,
    quat_log,
    quat_multiply,
    rotation_about,
)


def random_rotations(count: int, seed: int, max_angle: float = np.pi):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        axis = rng.normal(size=3)
        yield pin.exp3(axis / np.linalg.norm(axis) * rng.uniform(0.0, max_angle))


def pin_wxyz(rotation: np.ndarray) -> np.ndarray:
    x, y, z, w = pin.Quaternion(rotation).coeffs()
    q = np.array([w, x, y, z])
    result: np.ndarray = q if w >= 0 else -q
    return result


def test_quat_from_matrix_matches_pinocchio_and_has_nonnegative_w():
    for rotation in random_rotations(300, seed=1):
        q = quat_from_matrix(rotation)
        assert q[0] >= 0.0
        assert abs(np.linalg.norm(q) - 1.0) < 1e-14
        np.testing.assert_allclose(q, pin_wxyz(rotation), atol=1e-12)
        np.testing.assert_allclose(matrix_from_quat(q), rotation, atol=1e-12)


@pytest.mark.parametrize(
    "rotation",
    [
        np.eye(3),
        rotation_about("x", np.pi),  # the three branches where the trace is -1
        rotation_about("y", np.pi),
        rotation_about("z", np.pi),
        rotation_about("x", np.pi - 1e-3),
        rotation_about("y", -(np.pi - 1e-3)),
        rotation_about("z", np.pi - 1e-3),
        pin.exp3(np.array([1.0, 1.0, 1.0]) / np.sqrt(3) * np.pi),
    ],
    ids=["identity", "x180", "y180", "z180", "x179", "y-179", "z179", "diag180"],
)
def test_quat_from_matrix_round_trips_on_every_branch(rotation):
    q = quat_from_matrix(rotation)
    np.testing.assert_allclose(matrix_from_quat(q), rotation, atol=1e-12)
    assert q[0] >= 0.0


def test_multiply_and_conjugate_match_rotation_products():
    rotations = list(random_rotations(40, seed=2))
    for a, b in zip(rotations[::2], rotations[1::2], strict=True):
        product = quat_multiply(quat_from_matrix(a), quat_from_matrix(b))
        np.testing.assert_allclose(matrix_from_quat(product), a @ b, atol=1e-12)
        inverse = quat_conjugate(quat_from_matrix(a))
        np.testing.assert_allclose(matrix_from_quat(inverse), a.T, atol=1e-12)
        identity = quat_multiply(quat_from_matrix(a), inverse)
        np.testing.assert_allclose(identity, [1, 0, 0, 0], atol=1e-14)


def test_log_is_half_the_rotation_vector_and_picks_the_short_way():
    for rotation in random_rotations(200, seed=3, max_angle=3.1):
        q = quat_from_matrix(rotation)
        np.testing.assert_allclose(2.0 * quat_log(q), pin.log3(rotation), atol=1e-10)
        np.testing.assert_allclose(2.0 * quat_log(-q), pin.log3(rotation), atol=1e-10)  # same rotation


def test_log_near_and_at_identity():
    for angle in (0.0, 1e-15, 1e-13, 1e-9, 1e-6):
        q = quat_from_matrix(rotation_about("z", angle))
        np.testing.assert_allclose(2.0 * quat_log(q), [0, 0, angle], rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(quat_log(np.array([1.0, 0, 0, 0])), np.zeros(3))


def test_log_at_half_turn_has_length_pi():
    q = quat_from_matrix(rotation_about("y", np.pi))
    np.testing.assert_allclose(np.abs(2.0 * quat_log(q)), [0, np.pi, 0], atol=1e-12)


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_rotation_about_is_the_exponential_of_the_axis(axis):
    unit = np.eye(3)["xyz".index(axis)]
    for angle in (-2.0, -0.3, 0.0, 0.7, np.pi):
        np.testing.assert_allclose(rotation_about(axis, angle), pin.exp3(unit * angle), atol=1e-14)


def test_rotation_about_an_unknown_axis_lists_the_accepted_ones():
    with pytest.raises(ValueError, match=r"'w'.*'x', 'y', 'z'"):
        rotation_about("w", 1.0)


def test_exp_is_pinocchios_exponential_and_the_inverse_of_log():
    rng = np.random.default_rng(3)
    vectors = np.vstack([rng.normal(size=(20, 3)), np.zeros((1, 3)), [[1e-14, 0.0, 0.0]]])
    quats = quat_exp(vectors)
    for vector, quat in zip(vectors, quats, strict=True):
        np.testing.assert_allclose(matrix_from_quat(quat), pin.exp3(vector), atol=1e-12)
        if np.linalg.norm(vector) < np.pi:
            np.testing.assert_allclose(2.0 * quat_log(quat), vector, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-15)
