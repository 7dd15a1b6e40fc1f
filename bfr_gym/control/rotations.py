"""Compatibility path of :mod:`bfr_gym.core.rotations` (new code imports that)."""

from bfr_gym.core.rotations import (
    matrix_from_quat,
    quat_conjugate,
    quat_from_matrix,
    quat_log,
    quat_multiply,
    rotation_about,
)

__all__ = ["matrix_from_quat", "quat_conjugate", "quat_from_matrix", "quat_log", "quat_multiply", "rotation_about"]
