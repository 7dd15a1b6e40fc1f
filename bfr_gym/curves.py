"""Paths beyond the line: a circular arc and a smooth spline through via-points, each with an orientation profile.

Every path here satisfies :class:`bfr_gym.paths.Path` (``s in [0, 1]``, world axes) and samples vectorised, so
that the controller's task (:func:`bfr_gym.control.inputs.sample_task`) costs little at reset.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bfr_gym.core.rotations import matrix_from_quat, quat_conjugate, quat_exp, quat_log, quat_multiply
from bfr_gym.errors import ConfigurationError
from bfr_gym.validation import finite_array

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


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


def _smoothstep(u: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``h(u) = 3u^2 - 2u^3`` and ``h'(u)``: zero slope at both ends."""
    return u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u)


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
        pairs = itertools.pairwise(quats)
        steps = np.array([2.0 * quat_log(quat_multiply(quat_conjugate(a), b)) for a, b in pairs])
        object.__setattr__(self, "keys", quats)
        object.__setattr__(self, "knots", np.array([0.0]) if m == 1 else s)
        object.__setattr__(self, "smooth", bool(smooth))
        object.__setattr__(self, "_steps", steps.reshape(m - 1, 3))

    def sample(self, s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Orientation (n, 4) and its rate ``d omega / d s`` [rad] (n, 3), world axes, at each of ``s`` (n,)."""
        if self.keys.shape[0] == 1:
            return np.tile(self.keys[0], (s.shape[0], 1)), np.zeros((s.shape[0], 3))
        segment, width, h, dh = self._interpolation(s)
        steps, starts = self._steps[segment], self.keys[segment]
        # omega = R(s) step h' / width in world axes; R(s) step = R_start step (step is the rotation's axis).
        rates = (matrix_from_quat(starts) @ steps[:, :, None])[:, :, 0] * (dh / width)[:, None]
        return self._quaternions(segment, h), rates

    def quaternions(self, s: FloatArray) -> FloatArray:
        """:meth:`sample`'s orientations (n, 4) alone (a task frame that turns with the tool needs no rates)."""
        if self.keys.shape[0] == 1:
            return np.tile(self.keys[0], (s.shape[0], 1))
        segment, _, h, _ = self._interpolation(s)
        return self._quaternions(segment, h)

    def _interpolation(self, s: FloatArray) -> tuple[NDArray[np.intp], FloatArray, FloatArray, FloatArray]:
        """Per ``s`` (n,): its segment, the segment's width in ``s``, the eased fraction ``h`` and ``dh / du``."""
        segment = np.clip(np.searchsorted(self.knots, s, side="right") - 1, 0, len(self.knots) - 2)
        width = self.knots[segment + 1] - self.knots[segment]
        u = np.clip((s - self.knots[segment]) / width, 0.0, 1.0)
        h, dh = _smoothstep(u) if self.smooth else (u, np.ones_like(u))
        return segment, width, h, dh

    def _quaternions(self, segment: NDArray[np.intp], h: FloatArray) -> FloatArray:
        quats = _normalised(quat_multiply(self.keys[segment], quat_exp(h[:, None] * self._steps[segment])))
        quats[quats[:, 0] < 0.0] *= -1.0
        return quats


class _Sampled:
    """The scalar :class:`bfr_gym.paths.Path` methods from the vectorised ``sample``."""

    def sample(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        raise NotImplementedError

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
        raise NotImplementedError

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
        ab, ac = b - a, c - a
        normal = np.cross(ab, ac)
        if np.linalg.norm(normal) < 1e-6 * max(1e-3, float(np.linalg.norm(ab) * np.linalg.norm(ac))):
            raise ConfigurationError("an ArcPath needs start, via and end on a circle (not on one line)")
        normal_sq = float(normal @ normal)
        centre = a + (np.cross(normal, ab) * (ac @ ac) + np.cross(ac, normal) * (ab @ ab)) / (2.0 * normal_sq)
        radius = float(np.linalg.norm(a - centre))
        u = (a - centre) / radius
        v = np.cross(normal / np.sqrt(normal_sq), u)
        sweep = float(np.arctan2((c - centre) @ v, (c - centre) @ u)) % (2.0 * np.pi)
        if radius * sweep < 1e-3:
            raise ConfigurationError("an ArcPath must be at least 1 mm long")
        object.__setattr__(self, "start", a)
        object.__setattr__(self, "via", b)
        object.__setattr__(self, "end", c)
        object.__setattr__(self, "orientation", orientation)
        object.__setattr__(self, "_frame", np.concatenate([centre, u, v, [radius, sweep]]))

    @property
    def length(self) -> float:
        return float(self._frame[9] * self._frame[10])

    def positions(self, s: FloatArray) -> FloatArray:
        frame = self._frame
        centre, u, v, radius, sweep = frame[:3], frame[3:6], frame[6:9], frame[9], frame[10]
        angle = (s * sweep)[:, None]
        position: FloatArray = centre + radius * (np.cos(angle) * u + np.sin(angle) * v)
        return position

    def sample(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        frame = self._frame
        u, v, radius, sweep = frame[3:6], frame[6:9], frame[9], frame[10]
        angle = (s * sweep)[:, None]
        position = self.positions(s)
        tangent = radius * sweep * (-np.sin(angle) * u + np.cos(angle) * v)
        quats, rates = self.orientation.sample(s)
        return position, quats, np.hstack([tangent, rates])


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
        chords = np.linalg.norm(np.diff(p, axis=0), axis=1)
        if np.any(chords < 1e-3):
            raise ConfigurationError("consecutive spline points must be at least 1 mm apart")
        knots = np.concatenate([[0.0], np.cumsum(chords)]) / chords.sum()
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "orientation", orientation)
        object.__setattr__(self, "_knots", knots)
        object.__setattr__(self, "_second", _natural_second_derivatives(knots, p))

    def _segments(self, s: FloatArray) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
        """Per ``s`` (n,): its segment ``i`` (n,), the segment's width ``h`` and the weights ``a``, ``b`` (n, 1)."""
        x = self._knots
        i = np.clip(np.searchsorted(x, s, side="right") - 1, 0, len(x) - 2)
        h = (x[i + 1] - x[i])[:, None]
        return i, h, (x[i + 1] - s)[:, None] / h, (s - x[i])[:, None] / h

    def _positions(self, i: IntArray, h: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
        m, p = self._second, self.points
        position: FloatArray = a * p[i] + b * p[i + 1] + ((a**3 - a) * m[i] + (b**3 - b) * m[i + 1]) * h * h / 6.0
        return position

    @functools.cached_property
    def length(self) -> float:
        """Arc length [m], of the polyline through 2001 evenly spaced ``s`` (computed when first asked)."""
        grid = np.linspace(0.0, 1.0, 2001)
        return float(np.linalg.norm(np.diff(self.positions(grid), axis=0), axis=1).sum())

    def positions(self, s: FloatArray) -> FloatArray:
        return self._positions(*self._segments(s))

    def sample(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        i, h, a, b = self._segments(s)
        m, p = self._second, self.points
        slope = (p[i + 1] - p[i]) / h + ((1.0 - 3.0 * a * a) * m[i] + (3.0 * b * b - 1.0) * m[i + 1]) * h / 6.0
        quats, rates = self.orientation.sample(s)
        return self._positions(i, h, a, b), quats, np.hstack([slope, rates])


def _natural_second_derivatives(knots: FloatArray, points: FloatArray) -> FloatArray:
    """Second derivatives (m, 3) of the natural cubic spline (zero at both ends) through ``points`` at ``knots``."""
    m = len(knots)
    second = np.zeros((m, 3))
    if m < 3:
        return second
    h = np.diff(knots)
    system = np.zeros((m - 2, m - 2))
    for i in range(m - 2):
        system[i, i] = 2.0 * (h[i] + h[i + 1])
        if i > 0:
            system[i, i - 1] = h[i]
        if i < m - 3:
            system[i, i + 1] = h[i + 1]
    slopes = np.diff(points, axis=0) / h[:, None]
    second[1:-1] = np.linalg.solve(system, 6.0 * np.diff(slopes, axis=0))
    return second


def _normalised(q: FloatArray) -> FloatArray:
    result: FloatArray = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return result
