"""A task: path with timing, free-motion region, and start configuration."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bfr_gym.control.region import ConstantBounds, FreeRegion, GoalShrinkingBounds, parse_axes
from bfr_gym.errors import ConfigurationError
from bfr_gym.paths import Timing
from bfr_gym.robot.reach import ArmReach

FloatArray = NDArray[np.float64]
#: Largest bound a free position axis [m] or rotation axis [rad] may have: more than the arm's reach, and
#: a rotation vector's length never exceeds pi.
MAX_POSITION_BOUND: Final = 1.0
MAX_ROTATION_BOUND: Final = np.pi
#: Lowest height of a path point above the floor [m], and the fastest path speed accepted [m/s].
MIN_HEIGHT: Final = 0.02
MAX_SPEED: Final = 1.0


def check_in_workspace(name: str, point: FloatArray, reach: ArmReach) -> None:
    """Refuse a path point (3,) [m] under the floor or beyond the arm's ``reach`` from its shoulder.

    Raises:
        ConfigurationError: saying which limit the point breaks.
    """
    if point[2] < MIN_HEIGHT:
        raise ConfigurationError(
            f"{name} = {point.round(4).tolist()} m lies below the floor clearance: z must be >= {MIN_HEIGHT} m"
        )
    distance = float(np.linalg.norm(point - reach.shoulder))
    if distance > reach.tcp_reach:
        raise ConfigurationError(
            f"{name} = {point.round(4).tolist()} m is {distance:.3f} m from the shoulder "
            f"{reach.shoulder.round(4).tolist()}, beyond the arm's reach of {reach.tcp_reach:.3f} m"
        )


#: Bounds a user may give: symmetric caps ``(k,)`` or ``(lower (k,), upper (k,))`` [m, rad].
BoundsSpec = Sequence[float] | tuple[Sequence[float], Sequence[float]] | NDArray[np.float64]


@dataclass(frozen=True)
class Task:
    """One episode's task.

    Attributes:
        timing: Path and speed.
        region: Free axes, bounds and task frame.
        q0: Start configuration [rad], (7,), with the TCP on the path start.
    """

    timing: Timing
    region: FreeRegion
    q0: FloatArray


def make_region(
    axes: str | Sequence[str],
    bounds: BoundsSpec | None,
    timing: Timing,
    shrink_to_goal: bool,
    frame: FloatArray | Callable[[float], ArrayLike] | None = None,
    default_caps: dict[str, float] | None = None,
) -> FreeRegion:
    """Free region from user-facing settings.

    Args:
        axes: Preset or axis names (see :func:`bfr_gym.control.region.parse_axes`).
        bounds: Symmetric caps (k,), or ``(lower, upper)`` each (k,); ``None`` takes ``default_caps``.
        timing: The path (the goal for shrinking bounds).
        shrink_to_goal: Bounds ``min(2 ||p(s) - p(1)||, cap)`` (the paper's) instead of constant ones.
        frame: Task frame (world from task), (3, 3), or a function of ``s`` returning one; ``None`` for world
            axes.
        default_caps: Cap per axis name, used when ``bounds`` is ``None``.

    Raises:
        ConfigurationError: for unknown axes, bounds of the wrong length, negative or inverted bounds.
    """
    names = parse_axes(axes)
    k = len(names)
    if bounds is None:
        if default_caps is None or any(a not in default_caps for a in names):
            raise ConfigurationError(f"free axes {names} need bounds: caps (k,) or (lower, upper)")
        lower = -np.array([default_caps[a] for a in names])
        upper = -lower
    else:
        try:
            array = np.asarray(bounds)
            if array.dtype.kind not in "iuf":
                raise TypeError("not real numbers")
            array = array.astype(float)
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"bounds must be numbers: caps ({k},) or (lower, upper), got {bounds!r}") from exc
        if array.shape == (k,):
            if np.any(array < 0.0):
                raise ConfigurationError(f"symmetric bound caps must be >= 0, got {array.tolist()}")
            lower, upper = -array, array
        elif array.shape == (2, k):
            lower, upper = array[0], array[1]
        else:
            raise ConfigurationError(
                f"bounds for axes {names} must have shape ({k},) (symmetric caps) or (2, {k}) (lower, upper); "
                f"got shape {array.shape}"
            )
    caps = np.array([MAX_POSITION_BOUND if a in ("x", "y", "z") else MAX_ROTATION_BOUND for a in names])
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))) or np.any(np.maximum(-lower, upper) > caps):
        raise ConfigurationError(
            f"bounds for axes {names} must be finite and at most {MAX_POSITION_BOUND} m (x, y, z) or pi rad "
            f"(rx, ry, rz) from the path; got lower={lower.tolist()}, upper={upper.tolist()}"
        )
    if not k:
        return FreeRegion(names, None, frame)
    schedule = GoalShrinkingBounds(timing.path, lower, upper) if shrink_to_goal else ConstantBounds(lower, upper)
    return FreeRegion(names, schedule, frame)
