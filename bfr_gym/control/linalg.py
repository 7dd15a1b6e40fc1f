"""Compatibility path of :mod:`bfr_gym.core.linalg` (new code imports that)."""

from bfr_gym.core.linalg import MAX_DAMPING, SINGULAR_VALUE_THRESHOLD, damped_pseudo_inverse

__all__ = ["MAX_DAMPING", "SINGULAR_VALUE_THRESHOLD", "damped_pseudo_inverse"]
