"""The curves' arithmetic, compiled: orientation profiles, circular arcs and natural cubic splines.

One implementation, used by the path classes of :mod:`bfr_gym.curves` (which add validation and the
:class:`bfr_gym.paths.Path` interface) and by the compiled task draws of RandomPath, which test candidate paths
before any object is built. Points are rows ``(n, 3)`` [m]; quaternions are (w, x, y, z); ``s`` runs over
[0, 1].
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.jit import jit
from bfr_gym.core.rotations import quat_rotate, rotation_error_into

FloatArray = NDArray[np.float64]

#: A spline segment's arc length is integrated over this many equal pieces, each by Gauss-Legendre quadrature
#: with :data:`LENGTH_NODES` nodes.
LENGTH_PIECES: Final = 16
LENGTH_NODES: Final = 8
_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(LENGTH_NODES)
#: Shortest chord between consecutive spline points, and shortest arc [m].
MIN_CHORD: Final = 1e-3
#: Layout of an arc's frame: centre (3), u (3), v (3), radius, sweep.
ARC_FRAME_SIZE: Final = 11


@jit
def _segment(knots: FloatArray, s: float) -> int:
    """Index ``i`` of the interval ``knots[i] <= s < knots[i + 1]``, clipped to the first and last interval."""
    i = int(np.searchsorted(knots, s, side="right")) - 1
    last: int = knots.shape[0] - 2
    return min(max(i, 0), last)


@jit
def profile_steps_into(keys: FloatArray, steps: FloatArray) -> None:
    """Rotation vector of each segment between consecutive ``keys`` (m, 4), in the first key's axes, into
    ``steps`` (m - 1, 3) [rad]: ``2 log(conj(a) b)``, the shorter way round (eq. 7's rotation error of the
    conjugates)."""
    for k in range(keys.shape[0] - 1):
        a, b = keys[k], keys[k + 1]
        rotation_error_into(np.array([a[0], -a[1], -a[2], -a[3]]), np.array([b[0], -b[1], -b[2], -b[3]]), steps[k])


@jit
def profile_into(
    keys: FloatArray,
    knots: FloatArray,
    steps: FloatArray,
    smooth: bool,
    s: FloatArray,
    quats: FloatArray,
    rates: FloatArray,
) -> None:
    """Orientation ``quats`` (n, 4), w >= 0, and its rate ``d omega / d s`` in world axes ``rates`` (n, 3) [rad]
    at each of ``s`` (n,): slerp from key to key (``keys`` (m, 4) at ``knots`` (m,), ``steps`` from
    :func:`profile_steps_into`), eased by ``3u^2 - 2u^3`` when ``smooth``."""
    for n in range(s.shape[0]):
        if keys.shape[0] == 1:
            quats[n, :] = keys[0]
            rates[n, :] = 0.0
            continue
        i = _segment(knots, s[n])
        width = knots[i + 1] - knots[i]
        u = min(max((s[n] - knots[i]) / width, 0.0), 1.0)
        h, dh = (u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u)) if smooth else (u, 1.0)
        x, y, z = steps[i, 0], steps[i, 1], steps[i, 2]
        angle = math.sqrt(x * x + y * y + z * z) * h
        half = 0.5 if angle < 1e-12 else math.sin(0.5 * angle) / angle  # exp(h step / 2) = (cos, half h step)
        ew, ex, ey, ez = math.cos(0.5 * angle), half * x * h, half * y * h, half * z * h
        aw, ax, ay, az = keys[i, 0], keys[i, 1], keys[i, 2], keys[i, 3]
        w = aw * ew - ax * ex - ay * ey - az * ez
        qx = aw * ex + ax * ew + ay * ez - az * ey
        qy = aw * ey - ax * ez + ay * ew + az * ex
        qz = aw * ez + ax * ey - ay * ex + az * ew
        norm = math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
        sign = -1.0 if w < 0.0 else 1.0
        quats[n, 0], quats[n, 1], quats[n, 2], quats[n, 3] = (
            sign * w / norm,
            sign * qx / norm,
            sign * qy / norm,
            sign * qz / norm,
        )
        # The step's axis is the same in the segment's start frame and at s: omega = R(key) step h' / width.
        scale = dh / width
        r0, r1, r2 = quat_rotate(keys[i], x, y, z)
        rates[n, 0], rates[n, 1], rates[n, 2] = scale * r0, scale * r1, scale * r2


@jit
def arc_frame_into(start: FloatArray, via: FloatArray, end: FloatArray, frame: FloatArray) -> int:
    """The circle from ``start`` through ``via`` to ``end`` (3,) [m] into ``frame`` (:data:`ARC_FRAME_SIZE`,):
    centre, unit ``u`` towards the start, unit ``v`` in the plane ahead of it, radius [m], sweep [rad] in
    [0, 2 pi). Returns 0, or 1 when the points lie on one line and 2 when the arc is shorter than
    :data:`MIN_CHORD`."""
    ab, ac = via - start, end - start
    normal = np.cross(ab, ac)
    normal_norm = math.sqrt(normal @ normal)
    if normal_norm < 1e-6 * max(1e-3, math.sqrt(ab @ ab) * math.sqrt(ac @ ac)):
        return 1
    normal_sq = normal @ normal
    centre = start + (np.cross(normal, ab) * (ac @ ac) + np.cross(ac, normal) * (ab @ ab)) / (2.0 * normal_sq)
    offset = start - centre
    radius = math.sqrt(offset @ offset)
    u = offset / radius
    v = np.cross(normal / math.sqrt(normal_sq), u)
    to_end = end - centre
    sweep = math.atan2(to_end @ v, to_end @ u) % (2.0 * math.pi)
    frame[0:3], frame[3:6], frame[6:9], frame[9], frame[10] = centre, u, v, radius, sweep
    return 2 if radius * sweep < MIN_CHORD else 0


@jit
def arc_into(frame: FloatArray, s: FloatArray, positions: FloatArray, tangents: FloatArray) -> None:
    """Positions (n, 3) [m] and ``d p / d s`` ``tangents`` (n, 3) [m] on the arc of ``frame`` at ``s`` (n,)."""
    radius, sweep = frame[9], frame[10]
    for n in range(s.shape[0]):
        c, d = math.cos(s[n] * sweep), math.sin(s[n] * sweep)
        for j in range(3):
            positions[n, j] = frame[j] + radius * (c * frame[3 + j] + d * frame[6 + j])
            tangents[n, j] = radius * sweep * (-d * frame[3 + j] + c * frame[6 + j])


@jit
def spline_set_up(points: FloatArray, knots: FloatArray, second: FloatArray) -> bool:
    """Chord-length ``knots`` (m,) and the natural cubic spline's second derivatives ``second`` (m, 3) at them
    (zero at both ends) through ``points`` (m, 3) [m]; False if two consecutive points are closer than
    :data:`MIN_CHORD`."""
    m = points.shape[0]
    knots[0] = 0.0
    for i in range(1, m):
        chord = math.sqrt(np.sum((points[i] - points[i - 1]) ** 2))
        if chord < MIN_CHORD:
            return False
        knots[i] = knots[i - 1] + chord
    knots /= knots[m - 1]
    second[:] = 0.0
    if m < 3:
        return True
    # Tridiagonal system for the interior second derivatives, solved by elimination (diagonally dominant).
    h = np.diff(knots)
    slopes = (points[1:] - points[:-1]) / h.reshape(-1, 1)
    diagonal, rhs = np.empty(m - 2), np.empty((m - 2, 3))
    for i in range(m - 2):
        diagonal[i] = 2.0 * (h[i] + h[i + 1])
        rhs[i] = 6.0 * (slopes[i + 1] - slopes[i])
        if i > 0:
            ratio = h[i] / diagonal[i - 1]
            diagonal[i] -= ratio * h[i]
            rhs[i] -= ratio * rhs[i - 1]
    for i in range(m - 3, -1, -1):  # second[m - 1] is 0: the natural end
        second[i + 1] = (rhs[i] - h[i + 1] * second[i + 2]) / diagonal[i]
    return True


@jit
def spline_into(
    knots: FloatArray, points: FloatArray, second: FloatArray, s: FloatArray, positions: FloatArray, slopes: FloatArray
) -> None:
    """Positions (n, 3) [m] and ``d p / d s`` ``slopes`` (n, 3) [m] of the spline of :func:`spline_set_up` at
    ``s`` (n,)."""
    for n in range(s.shape[0]):
        i = _segment(knots, s[n])
        h = knots[i + 1] - knots[i]
        a, b = (knots[i + 1] - s[n]) / h, (s[n] - knots[i]) / h
        for j in range(3):
            low, high = second[i, j], second[i + 1, j]
            positions[n, j] = (
                a * points[i, j] + b * points[i + 1, j] + ((a * a * a - a) * low + (b * b * b - b) * high) * h * h / 6.0
            )
            slopes[n, j] = (points[i + 1, j] - points[i, j]) / h + (
                (1.0 - 3.0 * a * a) * low + (3.0 * b * b - 1.0) * high
            ) * h / 6.0


@jit
def spline_length(knots: FloatArray, points: FloatArray, second: FloatArray) -> float:
    """Arc length [m] of the spline of :func:`spline_set_up`: the integral of ``|d p / d s|`` by composite
    Gauss-Legendre quadrature, :data:`LENGTH_PIECES` pieces per segment of :data:`LENGTH_NODES` nodes each
    (within 1e-8 of the length, relative, while the speed along the spline stays above a tenth of its largest;
    where the spline nearly stops and turns back the speed has a kink and the error grows to about 1e-5)."""
    per_segment = LENGTH_PIECES * LENGTH_NODES
    segments = knots.shape[0] - 1
    s, weights = np.empty(segments * per_segment), np.empty(segments * per_segment)
    for i in range(segments):
        width = (knots[i + 1] - knots[i]) / LENGTH_PIECES
        for piece in range(LENGTH_PIECES):
            for k in range(LENGTH_NODES):
                n = (i * LENGTH_PIECES + piece) * LENGTH_NODES + k
                s[n] = knots[i] + width * (piece + 0.5 * (1.0 + _GAUSS_NODES[k]))
                weights[n] = 0.5 * width * _GAUSS_WEIGHTS[k]
    positions, slopes = np.empty((s.shape[0], 3)), np.empty((s.shape[0], 3))
    spline_into(knots, points, second, s, positions, slopes)
    length = 0.0
    for n in range(s.shape[0]):
        length += weights[n] * math.sqrt(slopes[n, 0] ** 2 + slopes[n, 1] ** 2 + slopes[n, 2] ** 2)
    return length
