"""End-effector paths ``x_d(s)``, ``s in [0, 1]`` (eq. 3), and their timing along the path."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bfr_gym.errors import ConfigurationError
from bfr_gym.validation import finite_array

FloatArray = NDArray[np.float64]


@runtime_checkable
class Path(Protocol):
    """A path of end-effector poses parameterised by ``s in [0, 1]``."""

    @property
    def length(self) -> float:
        """Length of the position path [m], > 0."""
        ...

    def position(self, s: float) -> FloatArray:
        """``p_d(s)`` [m], shape (3,)."""
        ...

    def quaternion(self, s: float) -> FloatArray:
        """``Q_d(s)``, unit quaternion (w, x, y, z), shape (4,)."""
        ...

    def derivative(self, s: float) -> FloatArray:
        """``d x_d / d s``: linear [m] and angular [rad] rates per unit of ``s``, world axes, shape (6,)."""
        ...


@dataclass(frozen=True)
class LinePath:
    """Straight line from ``start`` to ``end`` with a constant orientation (the paper's case study).

    Args:
        start: ``P1`` [m], shape (3,).
        end: ``P2`` [m], shape (3,), at least 1 mm from ``start``.
        quat: Constant orientation, unit quaternion (w, x, y, z), shape (4,).
    """

    start: FloatArray
    end: FloatArray
    quat: FloatArray
    _delta: FloatArray = field(init=False, repr=False)

    def __init__(self, start: ArrayLike, end: ArrayLike, quat: ArrayLike) -> None:
        start_ = finite_array("start", start, (3,))
        end_ = finite_array("end", end, (3,))
        quat_ = finite_array("quat", quat, (4,))
        if abs(np.linalg.norm(quat_) - 1.0) > 1e-6:
            raise ConfigurationError(f"quat must be a unit quaternion (w, x, y, z), got norm {np.linalg.norm(quat_)}")
        if np.linalg.norm(end_ - start_) < 1e-3:
            raise ConfigurationError("a LinePath needs start and end at least 1 mm apart")
        object.__setattr__(self, "start", start_)
        object.__setattr__(self, "end", end_)
        object.__setattr__(self, "quat", quat_ / np.linalg.norm(quat_))
        object.__setattr__(self, "_delta", end_ - start_)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self._delta))

    def position(self, s: float) -> FloatArray:
        return self.start + s * self._delta

    def quaternion(self, s: float) -> FloatArray:
        return self.quat

    def derivative(self, s: float) -> FloatArray:
        return np.concatenate([self._delta, np.zeros(3)])


@dataclass(frozen=True)
class PathTiming:
    """Travel along ``path`` at constant speed along the position path, then hold the end pose.

    Args:
        path: The path.
        speed: Speed along the path [m/s], > 0 (paper: 0.125).
    """

    path: Path
    speed: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.speed) and self.speed > 0.0):
            raise ConfigurationError(f"speed must be a positive finite number [m/s], got {self.speed!r}")

    @property
    def duration(self) -> float:
        """Time to reach ``s = 1`` [s]."""
        return self.path.length / self.speed

    def progress(self, t: float) -> float:
        """``s(t)`` in [0, 1]."""
        return min(1.0, max(0.0, t / self.duration))

    def target(self, t: float) -> tuple[float, FloatArray, FloatArray, FloatArray]:
        """Target at time ``t`` [s]: ``(s, p_d [m] (3,), Q_d (4,), v_d [m/s, rad/s] (6,))``."""
        s = self.progress(t)
        rate = 1.0 / self.duration if 0.0 <= t < self.duration else 0.0
        return s, self.path.position(s), self.path.quaternion(s), self.path.derivative(s) * rate
