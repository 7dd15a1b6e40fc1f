"""Paths beyond the line: a circular arc and a smooth spline through via-points, each with an orientation profile.

Every path here satisfies :class:`bfr_gym.paths.Path` (``s in [0, 1]``, world axes) and samples vectorised, so
that the controller's task (:func:`bfr_gym.control.inputs.sample_task`) costs little at reset.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bfr_gym.core.curve_math import (
    ARC_FRAME_SIZE,
    arc_frame_into,
    arc_into,
    profile_into,
    profile_steps_into,
    spline_into,
    spline_length,
    spline_set_up,
)
from bfr_gym.errors import ConfigurationError
from bfr_gym.validation import finite_array

FloatArray = NDArray[np.float64]


def _unit_quaternions(name: str, value: ArrayLike) -> FloatArray:
    quats = np.atleast_2d(finite_array(name, value, np.shape(value)))
    if quats.ndim != 2 or quats.shape[1] != 4 or quats.shape[0] < 1:
        raise ConfigurationError(f"{name} must be unit quaternions (w, x, y, z), shape (m, 4), got {np.shape(value)}")
    norms = np.linalg.norm(quats, axis=1)
    if np.any(np.abs(norms - 1.0) > 1e-6):
        raise ConfigurationError(f"{name} must be unit quaternions, got norms {norms.round(6).tolist()}")
    quats = np.array(quats / norms[:, None])
    for i in range(1, len(quats)):  # the shorter way between neighbours
        if quats[i] @ quats[i - 1] < 0.0:
            quats[i] = -quats[i]
    return quats


def _parameters(s: FloatArray) -> FloatArray:
    """``s`` (n,) as the kernels read it: float64 in C order."""
    return np.ascontiguousarray(s, dtype=np.float64).reshape(-1)


@dataclass(frozen=True)
class OrientationProfile:
    """Orientation along ``s``: slerp between key orientations at increasing ``s``.

    Args:
        keys: Key orientations, unit quaternions (w, x, y, z), shape (m, 4), m >= 1 (one: constant).
        knots: ``s`` of each key, shape (m,), from 0 to 1 increasing; default evenly spaced.
        smooth: Ease each segment with ``3u^2 - 2u^3``, so the angular velocity is continuous (zero at the
            keys); False: plain slerp (constant angular velocity per segment).
    """

    keys: FloatArray
    knots: FloatArray
    smooth: bool = True
    _steps: FloatArray = field(init=False, repr=False)  # rotation vector of each segment, body axes [rad]

    def __init__(self, keys: ArrayLike, knots: ArrayLike | None = None, smooth: bool = True) -> None:
        quats = _unit_quaternions("keys", keys)
        m = quats.shape[0]
        s = np.linspace(0.0, 1.0, m) if knots is None else finite_array("knots", knots, (m,))
        if m > 1 and (s[0] != 0.0 or s[-1] != 1.0 or np.any(np.diff(s) <= 0.0)):
            raise ConfigurationError(f"knots must increase from 0 to 1, got {np.asarray(s).tolist()}")
        steps = np.empty((m - 1, 3))
        profile_steps_into(quats, steps)
        object.__setattr__(self, "keys", quats)
        object.__setattr__(self, "knots", np.array([0.0]) if m == 1 else np.array(s, dtype=np.float64))
        object.__setattr__(self, "smooth", bool(smooth))
        object.__setattr__(self, "_steps", steps)

    def sample(self, s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Orientation (n, 4) and its rate ``d omega / d s`` [rad] (n, 3), world axes, at each of ``s`` (n,)."""
        s = _parameters(s)
        quats, rates = np.empty((s.shape[0], 4)), np.empty((s.shape[0], 3))
        profile_into(self.keys, self.knots, self._steps, self.smooth, s, quats, rates)
        return quats, rates

    def quaternions(self, s: FloatArray) -> FloatArray:
        """:meth:`sample`'s orientations (n, 4) alone (a task frame that turns with the tool needs no rates)."""
        return self.sample(s)[0]


class _Sampled:
    """The :class:`bfr_gym.paths.Path` methods from a curve's compiled points and its orientation profile."""

    orientation: OrientationProfile

    def _sample_points(self, s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Positions (n, 3) [m] and their derivatives d/ds (n, 3) [m] at ``s`` (n,), float64 in C order."""
        raise NotImplementedError

    def sample(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        s = _parameters(s)
        position, derivative = self._sample_points(s)
        quats, rates = self.orientation.sample(s)
        return position, quats, np.hstack([derivative, rates])

    def position(self, s: float) -> FloatArray:
        result: FloatArray = self.sample(np.array([s]))[0][0]
        return result

    def quaternion(self, s: float) -> FloatArray:
        result: FloatArray = self.sample(np.array([s]))[1][0]
        return result

    def derivative(self, s: float) -> FloatArray:
        result: FloatArray = self.sample(np.array([s]))[2][0]
        return result

    def positions(self, s: FloatArray) -> FloatArray:
        """:meth:`sample`'s positions (n, 3) [m] alone (the bounds' schedule asks for distances at every window)."""
        return self._sample_points(_parameters(s))[0]

    @functools.cached_property
    def _end(self) -> FloatArray:
        return self.positions(np.ones(1))

    def distance_to_end(self, s: FloatArray) -> FloatArray:
        result: FloatArray = np.linalg.norm(self.positions(s) - self._end, axis=1)
        return result


@dataclass(frozen=True)
class ArcPath(_Sampled):
    """Circular arc from ``start`` through ``via`` to ``end``, at constant speed along it.

    Args:
        start, via, end: Points on the circle [m], (3,) each, not on one line.
        orientation: Orientation along the arc.
    """

    start: FloatArray
    via: FloatArray
    end: FloatArray
    orientation: OrientationProfile
    _frame: FloatArray = field(init=False, repr=False)  # centre (3), u (3), v (3), radius, sweep

    def __init__(self, start: ArrayLike, via: ArrayLike, end: ArrayLike, orientation: OrientationProfile) -> None:
        a, b, c = (finite_array(name, p, (3,)) for name, p in (("start", start), ("via", via), ("end", end)))
        frame = np.empty(ARC_FRAME_SIZE)
        problem = arc_frame_into(a, b, c, frame)
        if problem == 1:
            raise ConfigurationError("an ArcPath needs start, via and end on a circle (not on one line)")
        if problem == 2:
            raise ConfigurationError("an ArcPath must be at least 1 mm long")
        object.__setattr__(self, "start", a)
        object.__setattr__(self, "via", b)
        object.__setattr__(self, "end", c)
        object.__setattr__(self, "orientation", orientation)
        object.__setattr__(self, "_frame", frame)

    @property
    def length(self) -> float:
        return float(self._frame[9] * self._frame[10])

    def _sample_points(self, s: FloatArray) -> tuple[FloatArray, FloatArray]:
        positions, tangents = np.empty((s.shape[0], 3)), np.empty((s.shape[0], 3))
        arc_into(self._frame, s, positions, tangents)
        return positions, tangents


@dataclass(frozen=True)
class SplinePath(_Sampled):
    """Natural cubic spline through via-points (C2), parameterised by chord length.

    ``s`` runs over the chord-length fractions of the points, so the speed along the curve varies around the
    timing's mean (``length`` is the curve's arc length).

    Args:
        points: Via-points [m], shape (m, 3), m >= 2, consecutive ones at least 1 mm apart.
        orientation: Orientation along the spline.
    """

    points: FloatArray
    orientation: OrientationProfile
    _knots: FloatArray = field(init=False, repr=False)
    _second: FloatArray = field(init=False, repr=False)  # second derivatives at the knots, (m, 3)

    def __init__(self, points: ArrayLike, orientation: OrientationProfile) -> None:
        p = finite_array("points", points, np.shape(points))
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2:
            raise ConfigurationError(f"points must have shape (m, 3) with m >= 2, got {p.shape}")
        p = np.ascontiguousarray(p, dtype=np.float64)
        knots, second = np.empty(p.shape[0]), np.empty(p.shape)
        if not spline_set_up(p, knots, second):
            raise ConfigurationError("consecutive spline points must be at least 1 mm apart")
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "orientation", orientation)
        object.__setattr__(self, "_knots", knots)
        object.__setattr__(self, "_second", second)

    @functools.cached_property
    def length(self) -> float:
        """Arc length [m] (:func:`bfr_gym.core.curve_math.spline_length`; computed when first asked)."""
        return float(spline_length(self._knots, self.points, self._second))

    def _sample_points(self, s: FloatArray) -> tuple[FloatArray, FloatArray]:
        positions, slopes = np.empty((s.shape[0], 3)), np.empty((s.shape[0], 3))
        spline_into(self._knots, self.points, self._second, s, positions, slopes)
        return positions, slopes
