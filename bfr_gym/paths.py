"""End-effector paths ``x_d(s)``, ``s in [0, 1]`` (eq. 3), and their timing: constant speed or a trapezoidal profile.

Arcs and splines are in :mod:`bfr_gym.curves`.
"""

from __future__ import annotations

import math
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

    def sample(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`position`, :meth:`quaternion` and :meth:`derivative` at each of ``s`` (n,): (n, 3), (n, 4), (n, 6)."""
        ...

    def distance_to_end(self, s: FloatArray) -> FloatArray:
        """``||p(s) - p(1)||`` [m] at each of ``s`` (n,), shape (n,)."""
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
    _length: float = field(init=False, repr=False)  # read at every target a controller or policy samples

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
        object.__setattr__(self, "_length", float(np.linalg.norm(end_ - start_)))

    @property
    def length(self) -> float:
        return self._length

    def position(self, s: float) -> FloatArray:
        return self.start + s * self._delta

    def quaternion(self, s: float) -> FloatArray:
        return self.quat

    def derivative(self, s: float) -> FloatArray:
        return np.concatenate([self._delta, np.zeros(3)])

    def sample(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        quat, derivative = np.empty((s.shape[0], 4)), np.zeros((s.shape[0], 6))
        quat[:], derivative[:, :3] = self.quat, self._delta
        return self.start + s[:, None] * self._delta, quat, derivative

    def distance_to_end(self, s: FloatArray) -> FloatArray:
        d = self._delta
        result: FloatArray = (1.0 - s) * math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        return result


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
        s, position, quat, velocity = self.sample(np.array([float(t)]))
        return float(s[0]), position[0], quat[0], velocity[0]

    def sample_progress(self, times: FloatArray) -> FloatArray:
        """``s`` at each of ``times`` (n,) [s], as :meth:`sample` gives it, without the poses."""
        result: FloatArray = np.minimum(1.0, np.maximum(0.0, times / self.duration))
        return result

    def sample(self, times: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """:meth:`target` at each of ``times`` (n,) [s]: ``s`` (n,), ``p_d`` (n, 3), ``Q_d`` (n, 4), ``v_d`` (n, 6)."""
        duration = self.duration
        s = self.sample_progress(times)
        position, quat, derivative = self.path.sample(s)
        moving = (times >= 0.0) & (times < duration)
        velocity = np.where(moving[:, None], derivative / duration, 0.0)
        return s, position, quat, velocity


class Timing(Protocol):
    """How a path is travelled in time: what the controller samples (:class:`PathTiming`, :class:`SmoothTiming`)."""

    @property
    def path(self) -> Path: ...

    @property
    def duration(self) -> float:
        """Time to reach ``s = 1`` [s]; the end pose is held after it."""
        ...

    def progress(self, t: float) -> float:
        """``s(t)`` in [0, 1]."""
        ...

    def target(self, t: float) -> tuple[float, FloatArray, FloatArray, FloatArray]:
        """Target at time ``t`` [s]: ``(s, p_d [m] (3,), Q_d (4,), v_d [m/s, rad/s] (6,))``."""
        ...

    def sample(self, times: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """:meth:`target` at each of ``times`` (n,) [s]: ``s`` (n,), ``p_d`` (n, 3), ``Q_d`` (n, 4), ``v_d`` (n, 6)."""
        ...

    def sample_progress(self, times: FloatArray) -> FloatArray:
        """``s`` at each of ``times`` (n,) [s], as :meth:`sample` gives it."""
        ...


@dataclass(frozen=True)
class SmoothTiming:
    """Travel along ``path`` with a trapezoidal speed profile: accelerate at ``acceleration`` to ``speed``, cruise,
    brake to rest at the end (a triangular profile when the path is too short to reach ``speed``); ``s`` advances
    in proportion to the distance travelled.

    Args:
        path: The path.
        speed: Cruise speed along the path [m/s], > 0.
        acceleration: Largest rate of change of that speed [m/s^2], > 0.
    """

    path: Path
    speed: float
    acceleration: float

    def __post_init__(self) -> None:
        for name, value in (("speed", self.speed), ("acceleration", self.acceleration)):
            if not (np.isfinite(value) and value > 0.0):
                raise ConfigurationError(f"{name} must be a positive finite number, got {value!r}")

    def _profile(self) -> tuple[float, float, float]:
        """Peak speed [m/s], acceleration time [s], duration [s]."""
        length, accel = self.path.length, self.acceleration
        peak = min(self.speed, math.sqrt(accel * length))
        ramp = peak / accel
        return peak, ramp, 2.0 * ramp + (length - peak * ramp) / peak

    @property
    def duration(self) -> float:
        return self._profile()[2]

    def progress(self, t: float) -> float:
        return float(self.sample(np.array([float(t)]))[0][0])

    def target(self, t: float) -> tuple[float, FloatArray, FloatArray, FloatArray]:
        s, position, quat, velocity = self.sample(np.array([float(t)]))
        return float(s[0]), position[0], quat[0], velocity[0]

    def _progress(self, times: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``s`` and the time clipped to ``[0, duration]`` at each of ``times`` (n,) [s]."""
        peak, ramp, duration = self._profile()
        length, accel = self.path.length, self.acceleration
        t = np.clip(times, 0.0, duration)
        accelerating, braking = np.minimum(t, ramp), np.maximum(0.0, t - (duration - ramp))
        travelled = 0.5 * accel * accelerating**2 + peak * (t - accelerating) - 0.5 * accel * braking**2
        return np.where(times >= duration, 1.0, np.clip(travelled / length, 0.0, 1.0)), t

    def sample_progress(self, times: FloatArray) -> FloatArray:
        return self._progress(times)[0]

    def sample(self, times: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        peak, ramp, duration = self._profile()
        length, accel = self.path.length, self.acceleration
        s, t = self._progress(times)
        speed = np.where(t < ramp, accel * t, np.where(t > duration - ramp, accel * (duration - t), peak))
        moving = (times >= 0.0) & (times < duration)
        position, quat, derivative = self.path.sample(s)
        velocity = np.where(moving[:, None], derivative * (speed / length)[:, None], 0.0)
        return s, position, quat, velocity
