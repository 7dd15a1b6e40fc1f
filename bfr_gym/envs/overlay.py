"""What the environments draw over the robot: the path, the target, the TCP trace, and the bounds of
the free-motion region; and a camera that frames them. Pure geometry in world coordinates [m]; the
render modes are in :mod:`bfr_gym.envs.rendering`.

:func:`task_shapes` draws

* the path as a green tube ending in a green ball (the goal), the current target as a red ball;
* the TCP trace (its positions at the agent steps so far) as a thin yellow line;
* the position bounds as a translucent blue box around the target with its axes along the task frame
  ``region.frame(s)``: ``[lower, upper]`` along a free position axis, thin along a fixed one; thin blue
  lines through the box's corners show the same region along the whole path;
* the rotation bounds: per free rotation axis, a translucent magenta sector at the TCP in the plane
  normal to that axis, spanning ``[lower, upper]`` from the target's tool direction; a white ray in it
  is the tool's actual direction.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final

import mujoco
import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.rotations import matrix_from_quat
from bfr_gym.envs.task import Task

FloatArray = NDArray[np.float64]
RGBA = tuple[float, float, float, float]

PATH_RGBA: Final[RGBA] = (0.15, 0.75, 0.25, 0.9)
TARGET_RGBA: Final[RGBA] = (0.95, 0.1, 0.1, 1.0)
TRACE_RGBA: Final[RGBA] = (1.0, 0.85, 0.1, 1.0)
POSITION_FILL_RGBA: Final[RGBA] = (0.2, 0.55, 1.0, 0.3)
POSITION_EDGE_RGBA: Final[RGBA] = (0.35, 0.7, 1.0, 0.8)
ROTATION_FILL_RGBA: Final[RGBA] = (0.95, 0.2, 0.9, 0.35)
ROTATION_EDGE_RGBA: Final[RGBA] = (0.95, 0.3, 0.9, 1.0)
TOOL_RAY_RGBA: Final[RGBA] = (1.0, 1.0, 1.0, 1.0)
#: Share of its own colour a decoration emits: lit alike from either side, so colours read true.
EMISSION: Final = 0.5

#: Half width drawn for a position axis whose bounds are zero, so that a slab stays visible [m].
THIN: Final = 0.002
#: Radius of the rotation sectors [m], reaching beyond the tool tip, where the arm does not hide them.
SECTOR_RADIUS: Final = 0.15
#: Largest angle of one sector triangle [rad].
SECTOR_STEP: Final = 0.05
#: Points sampled along the path for its tube and for the envelope of the position bounds.
PATH_SAMPLES: Final = 33
#: Most segments drawn of the TCP trace (it is subsampled beyond).
TRACE_SEGMENTS: Final = 100

#: Camera (:func:`framing`): azimuth away from the path's normal [deg], elevation [deg], distance
#: ``a + b * path length`` [m], and the look-at point's share of the way from the base to the path's middle.
AZIMUTH_OFFSET: Final = 40.0
ELEVATION: Final = -35.0
DISTANCE: Final = (1.0, 0.5)
LOOKAT_SHARE: Final = 0.6

_GEOM = mujoco.mjtGeom


@dataclass(frozen=True)
class Shape:
    """One decoration geom, as MuJoCo's ``mjvGeom`` takes it.

    Attributes:
        kind: The ``mujoco.mjtGeom`` type.
        size: (3,): capsule (radius, half length, 0) [m], line (width, width [pixels], length [m]), sphere
            (radius, 0, 0) [m], box half sizes [m], triangle (1, 1, 0).
        pos: Centre [m], (3,), world; a line's start, a triangle's first corner.
        mat: World from geom, (3, 3) (a line runs along its z); for a triangle the columns are the two edges
            from ``pos`` [m] and the unit normal.
        rgba: Colour and opacity, each in [0, 1].
    """

    kind: Any
    size: FloatArray
    pos: FloatArray
    mat: FloatArray
    rgba: RGBA


def _unit(vector: FloatArray) -> FloatArray:
    result: FloatArray = vector / np.linalg.norm(vector)
    return result


def _frame_with_z(z: FloatArray) -> FloatArray:
    """A rotation (3, 3) whose third column is the unit vector ``z``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = _unit(helper - (helper @ z) * z)
    return np.column_stack([x, np.cross(z, x), z])


def capsule(start: FloatArray, end: FloatArray, radius: float, rgba: RGBA) -> Shape:
    """A tube of ``radius`` [m] from ``start`` to ``end`` [m], (3,) each."""
    axis = np.asarray(end, dtype=float) - start
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    return Shape(_GEOM.mjGEOM_CAPSULE, np.array([radius, length / 2, 0.0]), (start + end) / 2, _frame_with_z(z), rgba)


def line(start: FloatArray, end: FloatArray, width: float, rgba: RGBA) -> Shape:
    """A line ``width`` pixels wide from ``start`` to ``end`` [m], (3,) each: far cheaper to draw than a
    thin capsule (a few vertices, no mesh), which matters for software rendering."""
    axis = np.asarray(end, dtype=float) - start
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    return Shape(_GEOM.mjGEOM_LINE, np.array([width, width, length]), np.asarray(start, float), _frame_with_z(z), rgba)


def sphere(center: FloatArray, radius: float, rgba: RGBA) -> Shape:
    """A ball of ``radius`` [m] at ``center`` [m], (3,)."""
    return Shape(_GEOM.mjGEOM_SPHERE, np.array([radius, 0.0, 0.0]), np.asarray(center, float), np.eye(3), rgba)


def box(center: FloatArray, half_sizes: FloatArray, rotation: FloatArray, rgba: RGBA) -> Shape:
    """A box of ``half_sizes`` [m] (3,) along the columns of ``rotation`` (3, 3), centred at ``center`` [m]."""
    return Shape(_GEOM.mjGEOM_BOX, np.asarray(half_sizes, float), np.asarray(center, float), rotation, rgba)


def box_edges(
    center: FloatArray, half_sizes: FloatArray, rotation: FloatArray, width: float, rgba: RGBA
) -> list[Shape]:
    """The 12 edges of that box as lines ``width`` pixels wide."""
    corners = {
        signs: center + rotation @ (np.array(signs) * half_sizes) for signs in itertools.product((-1, 1), repeat=3)
    }
    return [
        line(corner, corners[(*signs[:i], 1, *signs[i + 1 :])], width, rgba)
        for signs, corner in corners.items()
        for i in range(3)
        if signs[i] == -1
    ]


def triangle(a: FloatArray, b: FloatArray, c: FloatArray, rgba: RGBA) -> Shape | None:
    """The triangle with corners ``a``, ``b``, ``c`` [m], (3,) each; None when degenerate.

    MuJoCo draws a triangle geom with corners ``pos``, ``pos + mat[:, 0] size[0]``, ``pos + mat[:, 1]
    size[1]``, so non-orthonormal columns give any triangle."""
    edge_b, edge_c = b - a, c - a
    normal = np.cross(edge_b, edge_c)
    if np.linalg.norm(normal) < 1e-12:
        return None
    return Shape(
        _GEOM.mjGEOM_TRIANGLE, np.array([1.0, 1.0, 0.0]), a, np.column_stack([edge_b, edge_c, _unit(normal)]), rgba
    )


def _rotate(axis: FloatArray, angle: float, vector: FloatArray) -> FloatArray:
    """``vector`` (3,) rotated by ``angle`` [rad] about the unit ``axis`` (3,) (Rodrigues)."""
    cos, sin = math.cos(angle), math.sin(angle)
    result: FloatArray = vector * cos + np.cross(axis, vector) * sin + axis * (axis @ vector) * (1.0 - cos)
    return result


def bounds6(task: Task, s: float, t: float) -> tuple[FloatArray, FloatArray]:
    """``(lower, upper)`` deviation bounds at ``(s, t)`` [m, rad], (6,) each in the task frame, 0 on the
    axes that are not free."""
    region = task.region
    lower, upper = np.zeros(6), np.zeros(6)
    if region.k:
        lower[region.mask], upper[region.mask] = region.bounds(s, t)
    return lower, upper


def path_shapes(task: Task, s: float) -> list[Shape]:
    """The path as a tube [m], its goal, and the target at ``s``."""
    path = task.timing.path
    points = [path.position(float(u)) for u in np.linspace(0.0, 1.0, PATH_SAMPLES)]
    chord = _unit(points[-1] - points[0])
    if max(float(np.linalg.norm(np.cross(p - points[0], chord))) for p in points) < 1e-4:
        points = [points[0], points[-1]]  # a straight path: one tube
    shapes = [capsule(a, b, 0.006, PATH_RGBA) for a, b in itertools.pairwise(points)]
    return [*shapes, sphere(points[-1], 0.012, PATH_RGBA), sphere(path.position(s), 0.02, TARGET_RGBA)]


def trace_shapes(trace: Sequence[FloatArray]) -> list[Shape]:
    """The TCP positions [m] (n, 3) joined by a thin line, at most :data:`TRACE_SEGMENTS` segments."""
    if len(trace) < 2:
        return []
    points = [*trace[:: max(1, len(trace) // TRACE_SEGMENTS)], trace[-1]]
    return [line(a, b, 3.0, TRACE_RGBA) for a, b in itertools.pairwise(points)]


def position_bound_shapes(task: Task, s: float, t: float) -> list[Shape]:
    """The position bounds at the target ``(s, t)`` as a box (fill and edges), and their envelope along
    the path as lines through the box corners; nothing when no position axis is free."""
    free = task.region.mask[:3]
    if not free.any():
        return []
    path, region = task.timing.path, task.region
    lower, upper = bounds6(task, s, t)
    rotation = region.frame(s)
    center = path.position(s) + rotation @ ((lower[:3] + upper[:3]) / 2)
    half = np.maximum((upper[:3] - lower[:3]) / 2, THIN)
    shapes = [
        box(center, half, rotation, POSITION_FILL_RGBA),
        *box_edges(center, half, rotation, 2.0, POSITION_EDGE_RGBA),
    ]

    # One line per distinct corner: a corner picks lower or upper on each free axis.
    duration = task.timing.duration
    corners: list[list[FloatArray]] = []
    for u in np.linspace(0.0, 1.0, PATH_SAMPLES):
        low, high = bounds6(task, float(u), float(u) * duration)
        frame, origin = region.frame(float(u)), path.position(float(u))
        picks = itertools.product(*[(low[i], high[i]) if free[i] else (0.0,) for i in range(3)])
        corners.append([origin + frame @ np.array(pick) for pick in picks])
    for before, after in itertools.pairwise(corners):
        shapes += [line(a, b, 1.0, POSITION_EDGE_RGBA) for a, b in zip(before, after, strict=True)]
    return shapes


def rotation_bound_shapes(
    task: Task, s: float, t: float, tcp_position: FloatArray, tcp_rotation: FloatArray
) -> list[Shape]:
    """Per free rotation axis, the sector of allowed tool directions at the TCP and the actual one.

    The sector lies in the plane normal to the axis (world: ``frame(s)[:, i]``) and spans ``[lower,
    upper]`` about it from the target's tool direction (its z axis, pointing out of the tool), or from
    its x axis when the rotation axis is nearly the tool axis (a spin about the tool).

    Args:
        task: The task.
        s: Path parameter of the target.
        t: Time [s].
        tcp_position: TCP position [m], (3,).
        tcp_rotation: TCP orientation, world from tool, (3, 3).
    """
    region = task.region
    lower, upper = bounds6(task, s, t)
    target = matrix_from_quat(task.timing.path.quaternion(s))
    frame = region.frame(s)
    shapes: list[Shape] = []
    for i in (3, 4, 5):
        if not region.mask[i]:
            continue
        axis = frame[:, i - 3]
        column = 2 if np.linalg.norm(np.cross(axis, target[:, 2])) > 0.3 else 0
        reference, actual = (m[:, column] - (m[:, column] @ axis) * axis for m in (target, tcp_rotation))
        reference = _unit(reference)
        steps = max(1, math.ceil((upper[i] - lower[i]) / SECTOR_STEP))
        rim = [
            tcp_position + SECTOR_RADIUS * _rotate(axis, float(a), reference)
            for a in np.linspace(lower[i], upper[i], steps + 1)
        ]
        for a, b in itertools.pairwise(rim):
            fill = triangle(tcp_position, a, b, ROTATION_FILL_RGBA)
            shapes += [line(a, b, 2.0, ROTATION_EDGE_RGBA), *([fill] if fill is not None else [])]
        shapes += [
            line(tcp_position, rim[0], 1.0, ROTATION_EDGE_RGBA),
            line(tcp_position, rim[-1], 1.0, ROTATION_EDGE_RGBA),
        ]
        if np.linalg.norm(actual) > 1e-9:
            shapes.append(capsule(tcp_position, tcp_position + SECTOR_RADIUS * _unit(actual), 0.002, TOOL_RAY_RGBA))
    return shapes


def task_shapes(
    task: Task, t: float, trace: Sequence[FloatArray], tcp_position: FloatArray, tcp_rotation: FloatArray
) -> list[Shape]:
    """Everything drawn over the robot at time ``t`` [s], in drawing priority (the trace last).

    Args:
        task: The task.
        t: Time since reset [s].
        trace: TCP positions so far [m], each (3,).
        tcp_position: TCP position now [m], (3,).
        tcp_rotation: TCP orientation now, world from tool, (3, 3).
    """
    s = task.timing.progress(t)
    return [
        *path_shapes(task, s),
        *rotation_bound_shapes(task, s, t, tcp_position, tcp_rotation),
        *position_bound_shapes(task, s, t),
        *trace_shapes(trace),
    ]


def add_shapes(scene: mujoco.MjvScene, shapes: Sequence[Shape]) -> int:
    """Append ``shapes`` to ``scene``'s geoms while room is left; returns how many were added."""
    added = 0
    for shape in shapes:
        if scene.ngeom >= scene.maxgeom:
            break
        mujoco.mjv_initGeom(
            scene.geoms[scene.ngeom],
            shape.kind,
            shape.size,
            shape.pos,
            shape.mat.ravel(),
            np.array(shape.rgba, np.float32),
        )
        scene.geoms[scene.ngeom].emission = EMISSION
        scene.ngeom += 1
        added += 1
    return added


@dataclass(frozen=True)
class CameraPose:
    """A free camera: the point it looks at [m] (3,), its distance from it [m], azimuth and elevation [deg]."""

    lookat: FloatArray
    distance: float
    azimuth: float
    elevation: float

    def apply(self, camera: mujoco.MjvCamera) -> None:
        """Point ``camera`` this way."""
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = self.lookat
        camera.distance, camera.azimuth, camera.elevation = self.distance, self.azimuth, self.elevation


def framing(task: Task | None) -> CameraPose:
    """A camera on the far side of the path from the robot's base, looking at it past its middle, turned
    :data:`AZIMUTH_OFFSET` from the path's normal and looking down at :data:`ELEVATION`, so that the
    path, the planes normal to it, the horizontal and the arm are all seen at an angle; ``None``: a view
    of the arm alone."""
    if task is None:
        return CameraPose(np.array([0.15, 0.0, 0.45]), 1.6, 155.0, -25.0)
    path = task.timing.path
    middle = path.position(0.5)
    length = float(np.linalg.norm(path.position(1.0) - path.position(0.0)))
    along = (path.position(1.0) - path.position(0.0))[:2]
    # The path's horizontal normal, pointing away from the base (for a vertical path: from the base to it).
    outwards = np.array([along[1], -along[0]]) if np.linalg.norm(along) > 1e-6 else middle[:2] + np.array([1e-6, 0.0])
    outwards = outwards if outwards @ middle[:2] >= 0.0 else -outwards
    azimuth = math.degrees(math.atan2(-outwards[1], -outwards[0])) + AZIMUTH_OFFSET
    # Half-way between the path and the arm's middle height (0.55 m), so that neither is cut off.
    lookat = np.array([LOOKAT_SHARE * middle[0], LOOKAT_SHARE * middle[1], 0.5 * (middle[2] + 0.55)])
    return CameraPose(lookat, DISTANCE[0] + DISTANCE[1] * length, azimuth, ELEVATION)
