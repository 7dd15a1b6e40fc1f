"""The free-motion region ``A(s)`` (eq. 4): which directions ``xi`` may deviate, in which frame, how far."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bfr_gym.core.jit import jit
from bfr_gym.errors import ConfigurationError, InputError
from bfr_gym.paths import Path
from bfr_gym.validation import finite_array

FloatArray = NDArray[np.float64]

#: Task-space directions, in the order of the 6-vectors used everywhere.
AXIS_NAMES: tuple[str, ...] = ("x", "y", "z", "rx", "ry", "rz")
#: The paper's three cases (Section 5).
AXIS_PRESETS: dict[str, tuple[str, ...]] = {"none": (), "ry": ("ry",), "full": ("x", "z", "rx", "ry", "rz")}


def parse_axes(axes: str | Sequence[str]) -> tuple[str, ...]:
    """Free axes from a preset name (``"none"``, ``"ry"``, ``"full"``) or a sequence of axis names.

    Returns:
        The axis names in :data:`AXIS_NAMES` order, without duplicates.

    Raises:
        ConfigurationError: for an unknown preset or axis name, or a repeated axis.
    """
    if isinstance(axes, str):
        if axes in AXIS_PRESETS:
            return AXIS_PRESETS[axes]
        if axes not in AXIS_NAMES:
            raise ConfigurationError(
                f"unknown free axes {axes!r}; accepted are a preset {tuple(AXIS_PRESETS)} "
                f"or a sequence of axis names from {AXIS_NAMES}"
            )
        axes = (axes,)
    names = tuple(axes)
    unknown = [a for a in names if a not in AXIS_NAMES]
    if unknown:
        raise ConfigurationError(f"unknown axis names {unknown}; accepted axis names are {AXIS_NAMES}")
    if len(set(names)) != len(names):
        raise ConfigurationError(f"free axes {names} name an axis twice")
    return tuple(a for a in AXIS_NAMES if a in names)


class BoundSchedule(Protocol):
    """Deviation bounds ``[xi_under(s, t), xibar(s, t)]`` of the free axes (eq. 4)."""

    def __call__(self, s: float, t: float) -> tuple[FloatArray, FloatArray]:
        """``(lower, upper)`` deviation bounds [m, rad], each shape (k,), ``lower <= 0 <= upper``."""
        ...


@dataclass(frozen=True)
class ConstantBounds:
    """Bounds that do not change along the path.

    Args:
        lower: Lowest allowed deviation per free axis [m, rad], shape (k,), ``<= 0``.
        upper: Highest allowed deviation per free axis [m, rad], shape (k,), ``>= 0``.
    """

    lower: FloatArray
    upper: FloatArray

    def __call__(self, s: float, t: float) -> tuple[FloatArray, FloatArray]:
        return self.lower, self.upper

    def sample(self, s: FloatArray, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The bounds at each of ``(s, t)`` (n,): (n, k) each."""
        n = s.shape[0]
        return np.tile(self.lower, (n, 1)), np.tile(self.upper, (n, 1))


@dataclass(frozen=True)
class GoalShrinkingBounds:
    """The paper's bounds: ``min(gain * ||p(s) - p(1)||, cap)``, so no deviation is left at the goal.

    Args:
        path: The path whose end is the goal.
        lower_cap: Most negative deviation far from the goal [m, rad], shape (k,), ``<= 0``.
        upper_cap: Most positive deviation far from the goal [m, rad], shape (k,), ``>= 0``.
        gain: Bound per metre of remaining distance [1 or rad/m] (paper: 2).
    """

    path: Path
    lower_cap: FloatArray
    upper_cap: FloatArray
    gain: float = 2.0

    def __call__(self, s: float, t: float) -> tuple[FloatArray, FloatArray]:
        lower, upper = self.sample(np.array([float(s)]), np.array([float(t)]))
        return lower[0], upper[0]

    def sample(self, s: FloatArray, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The bounds at each of ``(s, t)`` (n,): (n, k) each."""
        room = (self.gain * self.path.distance_to_end(s))[:, None]
        return np.maximum(self.lower_cap, -room), np.minimum(self.upper_cap, room)


#: Where a new region's bounds (at t = 0) and frame are checked.
_CHECKED_S, _CHECKED_T = np.linspace(0.0, 1.0, 11), np.zeros(11)


def _are_rotations(frames: FloatArray) -> bool:
    """Whether every one of ``frames`` (..., 3, 3) is a rotation: ``np.allclose(R R^T, I, atol=1e-9)`` (its rtol
    1e-5 on the diagonal) and ``det R > 0``; NaN fails."""
    return bool(_are_rotations_compiled(np.ascontiguousarray(frames, dtype=np.float64).reshape(-1, 3, 3)))


@jit
def _are_rotations_compiled(frames: FloatArray) -> bool:
    for n in range(frames.shape[0]):
        f = frames[n]
        for i in range(3):
            for j in range(3):
                product = f[i, 0] * f[j, 0] + f[i, 1] * f[j, 1] + f[i, 2] * f[j, 2]
                identity = 1.0 if i == j else 0.0
                if not abs(product - identity) <= 1e-9 + 1e-5 * identity:
                    return False
        det = (
            f[0, 0] * (f[1, 1] * f[2, 2] - f[1, 2] * f[2, 1])
            - f[0, 1] * (f[1, 0] * f[2, 2] - f[1, 2] * f[2, 0])
            + f[0, 2] * (f[1, 0] * f[2, 1] - f[1, 1] * f[2, 0])
        )
        if not det > 0.0:
            return False
    return True


def _rotation(value: ArrayLike) -> FloatArray:
    rotation = finite_array("frame", value, (3, 3))
    if not _are_rotations(rotation):
        raise ConfigurationError("frame must be a rotation matrix (orthonormal, det +1), shape (3, 3)")
    return rotation


@dataclass(frozen=True)
class _ConstantFrame:
    """The same task frame at every ``s`` (a class, not a lambda, so that regions and envs pickle)."""

    rotation: FloatArray

    def __call__(self, s: float) -> FloatArray:
        return self.rotation


@dataclass(frozen=True)
class _CheckedFrame:
    """A user's frame function whose every value is checked to be a rotation."""

    frame: Callable[[float], ArrayLike]

    def __call__(self, s: float) -> FloatArray:
        return _rotation(self.frame(s))


class FreeRegion:
    """The region ``A(s)``: free axes, their bounds, and the task frame they are expressed in.

    Args:
        axes: Free axes: a preset (``"none"``, ``"ry"``, ``"full"``) or names from :data:`AXIS_NAMES`.
        bounds: Deviation bounds of those axes; ``None`` only when there are no free axes.
        frame: Task frame (world from task rotation), shape (3, 3), or a function of ``s`` returning
            one (for path-aligned frames). Default: world axes.

    Raises:
        ConfigurationError: for unknown axes, bounds of the wrong length, NaN, or impossible bounds
            (``lower > upper``, or a range that excludes the path itself: ``lower > 0`` or ``upper < 0``).
    """

    def __init__(
        self,
        axes: str | Sequence[str],
        bounds: BoundSchedule | None = None,
        frame: ArrayLike | Callable[[float], ArrayLike] | None = None,
    ) -> None:
        self.axes = parse_axes(axes)
        self.mask = np.array([a in self.axes for a in AXIS_NAMES])
        self.indices = np.flatnonzero(self.mask)
        if bounds is None:
            if self.axes:
                raise ConfigurationError(f"free axes {self.axes} need bounds")
            bounds = ConstantBounds(np.zeros(0), np.zeros(0))
        #: The bound schedule as given.
        self.schedule = bounds
        #: The task frame when it does not depend on ``s``, else None.
        self.constant_frame: FloatArray | None = None
        if callable(frame):
            self._frame: Callable[[float], FloatArray] = _CheckedFrame(frame)
        else:
            self.constant_frame = np.eye(3) if frame is None else _rotation(frame)
            self._frame = _ConstantFrame(self.constant_frame)
        if hasattr(bounds, "sample"):  # the shipped schedules: all points in one call (a reset makes a region)
            lower, upper = self.sample_bounds(_CHECKED_S, _CHECKED_T)
            if lower.shape != (_CHECKED_S.size, self.k) or upper.shape != lower.shape:
                raise ConfigurationError(f"bounds for axes {self.axes} must have {self.k} entries each")
            if not (np.isfinite(lower).all() and np.isfinite(upper).all()):
                raise ConfigurationError(f"bounds for axes {self.axes} must be finite")
        else:
            for s in _CHECKED_S:
                self.bounds(float(s), 0.0)
        if self.constant_frame is None:
            self.sample_frames(_CHECKED_S)  # checks each frame, in one call where the function samples

    @property
    def k(self) -> int:
        """Number of free axes."""
        return int(self.indices.size)

    def frame(self, s: float) -> FloatArray:
        """Task frame at ``s``: rotation world from task, shape (3, 3)."""
        return self._frame(s)

    def sample_frames(self, s: FloatArray) -> FloatArray:
        """Task frames at each of ``s`` (n,): (n, 3, 3), in one call where the frame function offers
        ``sample(s)`` (as :class:`bfr_gym.envs.random_path.ToolFrame` does), else one call per ``s``.

        Raises:
            ConfigurationError: if a frame is not a rotation.
        """
        if self.constant_frame is not None:
            return np.broadcast_to(self.constant_frame, (s.shape[0], 3, 3))
        sampled = getattr(self._frame.frame, "sample", None)  # type: ignore[attr-defined]
        if sampled is None:
            return np.array([self.frame(float(s_i)) for s_i in s]).reshape(-1, 3, 3)
        frames = np.asarray(sampled(s), dtype=float).reshape(-1, 3, 3)
        if not _are_rotations(frames):
            raise ConfigurationError("frame must be a rotation matrix (orthonormal, det +1) at every s")
        return frames

    def sample_bounds(self, s: FloatArray, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Bounds at each of ``(s, t)`` (n,): lower and upper (n, k) [m, rad].

        Raises:
            ConfigurationError: if the schedule returns impossible bounds.
        """
        sampled = getattr(self.schedule, "sample", None)
        if sampled is None:  # a user's schedule: checked at every sample
            rows = [self.bounds(float(s_i), float(t_i)) for s_i, t_i in zip(s, t, strict=True)]
            n = s.shape[0]
            return np.array([r[0] for r in rows]).reshape(n, self.k), np.array([r[1] for r in rows]).reshape(n, self.k)
        lower, upper = sampled(s, t)
        if not (lower.max(initial=0.0) <= 0.0 <= upper.min(initial=0.0)):  # NaN fails too
            raise ConfigurationError(f"bounds for axes {self.axes} must be finite with lower <= 0 <= upper")
        return lower, upper

    def bounds(self, s: float, t: float) -> tuple[FloatArray, FloatArray]:
        """Deviation bounds of the free axes at ``(s, t)`` [m, rad], each shape (k,).

        Raises:
            ConfigurationError: if the schedule returns impossible bounds.
        """
        lower, upper = self.schedule(s, t)
        try:
            lower = finite_array("lower bound", lower, (self.k,))
            upper = finite_array("upper bound", upper, (self.k,))
        except InputError as exc:
            raise ConfigurationError(f"bounds for axes {self.axes}: {exc}") from exc
        if np.any(lower > 0.0) or np.any(upper < 0.0):
            raise ConfigurationError(
                f"bounds at s={s:.3g} must satisfy lower <= 0 <= upper (the path itself must be allowed); "
                f"got lower={lower.tolist()}, upper={upper.tolist()} for axes {self.axes}"
            )
        return lower, upper
