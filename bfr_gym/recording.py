"""rerun-sdk logging of closed-loop runs: the arm in 3-D, the path, the bound region and the time series.

Import this module explicitly; ``import bfr_gym`` does not import rerun. Everything one run logs lies under
an entity prefix (e.g. ``paper/ry``)::

    {prefix}/world                      view coordinates (z up), static
    {prefix}/world/path                 desired path, static line strip
    {prefix}/world/robot/links          links between joint origins (pinocchio FK), per frame
    {prefix}/world/robot/joints         joint origins, per frame
    {prefix}/world/tcp                  tool-centre point, per frame
    {prefix}/world/tcp_trace            TCP trace so far, per frame
    {prefix}/world/target               target point on the path, per frame
    {prefix}/world/tool_axis/actual     TCP z axis, per frame
    {prefix}/world/tool_axis/desired    target z axis, per frame
    {prefix}/world/bound/envelope       edges of the position bound region along the path, static
    {prefix}/world/bound/box            position bound region around the target, per frame
    {prefix}/world/bound/tool_axis_arcs tool axis swept by each free rotation alone over its bounds, per frame
    {prefix}/joints/q_normalised        q_i / q_max_i, i = 1..7 (series)
    {prefix}/joints/limits              +-1 and +-a reference lines (series)
    {prefix}/deviation/position/{x,y,z} deviation [m] and, for free axes, its bounds (series)
    {prefix}/deviation/rotation/{rx,ry,rz} the same [rad]

The ``bound`` entities exist only when position (``box``, ``envelope``) or rotation (``tool_axis_arcs``)
axes are free. 3-D entities are logged on the ``sim_time`` timeline at a decimated rate, series at every
row. Rotation bounds are drawn in 3-D only as one arc per free rotation axis (the others held at zero): the
set of tool axes allowed by several rotation bounds at once is not drawn; the series plots show them exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final, Protocol

import numpy as np
import pinocchio as pin
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray

from bfr_gym.control.region import AXIS_NAMES
from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.kinematics import Kinematics

FloatArray = NDArray[np.float64]

#: Timeline of every time-varying entity [s].
TIMELINE: Final = "sim_time"
#: Default period of the 3-D frames [s].
FRAME_PERIOD: Final = 0.02
#: Length of the drawn tool axes and arcs [m].
TOOL_AXIS_LENGTH: Final = 0.15

_ORANGE: Final = (242, 115, 13)
_GREY: Final = (153, 153, 158)
_STEEL: Final = (204, 204, 217)
_RED: Final = (230, 40, 40)
_GREEN: Final = (40, 180, 70)
_BLUE: Final = (40, 110, 230)
_BOUND: Final = (150, 90, 220)
#: matplotlib's tab10 colours, one per joint (and reused for the six task axes).
_JOINT_COLOURS: Final = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75), (227, 119, 194),
)  # fmt: skip


class Trajectory(Protocol):
    """What :func:`log_trajectory` reads; :class:`bfr_gym.control.rollout.Rollout` is one.

    Attributes (N rows, one per control step): time [s] (N,); q [rad] (N, 7); deviation, bound_lower,
    bound_upper in the task frame [m, rad] (N, 6); tcp_position, target_position in the world [m] (N, 3).
    """

    @property
    def time(self) -> FloatArray: ...
    @property
    def q(self) -> FloatArray: ...
    @property
    def deviation(self) -> FloatArray: ...
    @property
    def bound_lower(self) -> FloatArray: ...
    @property
    def bound_upper(self) -> FloatArray: ...
    @property
    def tcp_position(self) -> FloatArray: ...
    @property
    def target_position(self) -> FloatArray: ...


def link_points(kinematics: Kinematics, q: FloatArray, data: pin.Data | None = None) -> FloatArray:
    """Points of the arm's stick figure at ``q`` (7,) [rad]: floor below the base, the seven joint origins,
    the flange and the tool-centre point, world [m], shape (10, 3).

    Runs ``pin.forwardKinematics`` and ``pin.updateFramePlacements`` on ``data`` (a fresh
    ``kinematics.model.createData()`` when ``None``), never on ``kinematics.data``.
    """
    model = kinematics.model
    work = model.createData() if data is None else data
    pin.forwardKinematics(model, work, np.asarray(q, dtype=float))
    pin.updateFramePlacements(model, work)
    joints = [np.array(work.oMi[i].translation) for i in range(1, model.njoints)]
    ends = [np.array(work.oMf[model.getFrameId(name)].translation) for name in ("flange", "tcp")]
    return np.array([np.zeros(3), *joints, *ends])


def frame_indices(time: FloatArray, period: float = FRAME_PERIOD) -> NDArray[np.intp]:
    """Rows of ``time`` (N,) [s] to draw at about one per ``period`` [s]; the first and last always."""
    if time.size == 0:
        return np.zeros(0, dtype=np.intp)
    marks = np.arange(float(time[0]), float(time[-1]), period)
    rows = np.searchsorted(time, marks)
    return np.unique(np.concatenate([rows, [time.size - 1]])).astype(np.intp)


def _segments(points: FloatArray) -> tuple[list[FloatArray], list[tuple[int, int, int]]]:
    """Link segments between consecutive points (zero-length ones dropped) and their colours."""
    strips: list[FloatArray] = []
    colours: list[tuple[int, int, int]] = []
    for i in range(len(points) - 1):
        if np.linalg.norm(points[i + 1] - points[i]) < 1e-9:
            continue
        strips.append(points[i : i + 2])
        is_tool = i == len(points) - 2
        colours.append(_STEEL if is_tool else (_ORANGE if len(strips) % 2 else _GREY))
    return strips, colours


def _quaternion_xyzw(rotation: FloatArray) -> FloatArray:
    return np.array(pin.Quaternion(rotation).coeffs())


def _free_mask(free_axes: Sequence[str]) -> NDArray[np.bool_]:
    unknown = [a for a in free_axes if a not in AXIS_NAMES]
    if unknown:
        raise ConfigurationError(f"unknown free axes {unknown}; accepted axis names are {AXIS_NAMES}")
    return np.array([a in free_axes for a in AXIS_NAMES])


def _check_shapes(trajectory: Trajectory) -> int:
    n = trajectory.time.shape[0]
    expected = {"q": 7, "deviation": 6, "bound_lower": 6, "bound_upper": 6, "tcp_position": 3, "target_position": 3}
    for name, width in expected.items():
        shape = np.shape(getattr(trajectory, name))
        if shape != (n, width):
            raise ConfigurationError(f"trajectory.{name} must have shape ({n}, {width}), got {shape}")
    if n == 0:
        raise ConfigurationError("trajectory has no rows")
    return int(n)


def _log_static(
    prefix: str,
    trajectory: Trajectory,
    free: NDArray[np.bool_],
    path_points: FloatArray,
    task_frame: FloatArray,
    critical_fraction: float | None,
    frames: NDArray[np.intp],
    recording: rr.RecordingStream | None,
) -> None:
    """View coordinates, path, position-bound envelope and the series styles."""
    world = f"{prefix}/world"
    rr.log(world, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True, recording=recording)
    rr.log(
        f"{world}/path", rr.LineStrips3D([path_points], radii=0.004, colors=[_BLUE]), static=True, recording=recording
    )
    if free[:3].any():
        lower, upper = trajectory.bound_lower[frames, :3], trajectory.bound_upper[frames, :3]
        centre = trajectory.target_position[frames]
        corners = []
        for pick in np.ndindex(2, 2, 2):
            offset = np.where(np.array(pick, dtype=bool), upper, lower)  # (F, 3) task frame
            corners.append(centre + offset @ task_frame.T)
        distinct = [c for i, c in enumerate(corners) if all(not np.allclose(c, d) for d in corners[:i])]
        rr.log(
            f"{world}/bound/envelope",
            rr.LineStrips3D(distinct, radii=0.0015, colors=[_BOUND]),
            static=True,
            recording=recording,
        )

    names = [f"q{i + 1}" for i in range(7)]
    rr.log(
        f"{prefix}/joints/q_normalised",
        rr.SeriesLines(names=names, colors=_JOINT_COLOURS),
        static=True,
        recording=recording,
    )
    levels = [1.0, -1.0] if critical_fraction is None else [1.0, critical_fraction, -critical_fraction, -1.0]
    level_names = (
        ["+1 (limit)", "-1 (limit)"]
        if critical_fraction is None
        else ["+1 (limit)", f"+a = {critical_fraction:g}", f"-a = {-critical_fraction:g}", "-1 (limit)"]
    )
    rr.log(
        f"{prefix}/joints/limits",
        rr.SeriesLines(names=level_names, colors=[(90, 90, 90)] * len(levels), widths=1.0),
        static=True,
        recording=recording,
    )
    t_ends = trajectory.time[[0, -1]]
    rr.send_columns(
        f"{prefix}/joints/limits",
        indexes=[rr.TimeColumn(TIMELINE, duration=t_ends)],
        columns=rr.Scalars.columns(scalars=np.tile(levels, (2, 1))),
        recording=recording,
    )

    for i, axis in enumerate(AXIS_NAMES):
        unit = "m" if i < 3 else "rad"
        entity = f"{prefix}/deviation/{'position' if i < 3 else 'rotation'}/{axis}"
        if free[i]:
            style = rr.SeriesLines(
                names=[f"{axis} deviation [{unit}]", f"{axis} lower bound", f"{axis} upper bound"],
                colors=[_JOINT_COLOURS[i % 7], _BOUND, _BOUND],
                widths=[2.0, 1.0, 1.0],
            )
        else:
            style = rr.SeriesLines(names=[f"{axis} deviation [{unit}] (not free)"], colors=[_JOINT_COLOURS[i % 7]])
        rr.log(entity, style, static=True, recording=recording)


def _log_series(
    prefix: str,
    trajectory: Trajectory,
    q_max: FloatArray,
    free: NDArray[np.bool_],
    recording: rr.RecordingStream | None,
) -> None:
    """Normalised joint positions and deviations at every row (``rr.send_columns``)."""
    index = [rr.TimeColumn(TIMELINE, duration=trajectory.time)]
    rr.send_columns(
        f"{prefix}/joints/q_normalised",
        indexes=index,
        columns=rr.Scalars.columns(scalars=trajectory.q / q_max),
        recording=recording,
    )
    for i, axis in enumerate(AXIS_NAMES):
        entity = f"{prefix}/deviation/{'position' if i < 3 else 'rotation'}/{axis}"
        values = trajectory.deviation[:, i : i + 1]
        if free[i]:
            values = np.column_stack([values, trajectory.bound_lower[:, i], trajectory.bound_upper[:, i]])
        rr.send_columns(entity, indexes=index, columns=rr.Scalars.columns(scalars=values), recording=recording)


def _log_frames(
    prefix: str,
    trajectory: Trajectory,
    kinematics: Kinematics,
    free: NDArray[np.bool_],
    task_frame: FloatArray,
    frames: NDArray[np.intp],
    recording: rr.RecordingStream | None,
) -> None:
    """Robot, TCP, trace, target, tool axes and bound markers at each of ``frames``."""
    world = f"{prefix}/world"
    model = kinematics.model
    work = model.createData()
    tcp_id = model.getFrameId("tcp")
    rotation_axes = [i for i in range(3, 6) if free[i]]
    sweep = np.linspace(0.0, 1.0, 25)
    for count, row in enumerate(frames):
        rr.set_time(TIMELINE, duration=float(trajectory.time[row]), recording=recording)
        points = link_points(kinematics, trajectory.q[row], work)
        strips, colours = _segments(points)
        rr.log(f"{world}/robot/links", rr.LineStrips3D(strips, radii=0.03, colors=colours), recording=recording)
        rr.log(
            f"{world}/robot/joints", rr.Points3D(points[1:8], radii=0.036, colors=[(60, 60, 60)]), recording=recording
        )
        tcp = trajectory.tcp_position[row]
        target = trajectory.target_position[row]
        rr.log(f"{world}/tcp", rr.Points3D([tcp], radii=0.012, colors=[_RED]), recording=recording)
        trace = trajectory.tcp_position[frames[: count + 1]]
        rr.log(f"{world}/tcp_trace", rr.LineStrips3D([trace], radii=0.003, colors=[_RED]), recording=recording)
        rr.log(f"{world}/target", rr.Points3D([target], radii=0.012, colors=[_GREEN]), recording=recording)

        rotation = np.array(work.oMf[tcp_id].rotation)
        # deviation = log(R R_d^T) in the task frame, so R_d = exp(-task_frame @ deviation_rot) R.
        desired = pin.exp3(-(task_frame @ trajectory.deviation[row, 3:])) @ rotation
        rr.log(
            f"{world}/tool_axis/actual",
            rr.Arrows3D(origins=[tcp], vectors=[TOOL_AXIS_LENGTH * rotation[:, 2]], radii=0.004, colors=[_RED]),
            recording=recording,
        )
        rr.log(
            f"{world}/tool_axis/desired",
            rr.Arrows3D(origins=[target], vectors=[TOOL_AXIS_LENGTH * desired[:, 2]], radii=0.004, colors=[_GREEN]),
            recording=recording,
        )

        lower, upper = trajectory.bound_lower[row], trajectory.bound_upper[row]
        if free[:3].any():
            centre = target + task_frame @ (0.5 * (lower[:3] + upper[:3]))
            rr.log(
                f"{world}/bound/box",
                rr.Boxes3D(
                    centers=[centre],
                    half_sizes=[0.5 * (upper[:3] - lower[:3])],
                    quaternions=[rr.Quaternion(xyzw=_quaternion_xyzw(task_frame))],
                    colors=[_BOUND],
                    radii=0.002,
                ),
                recording=recording,
            )
        if rotation_axes:
            arcs = []
            for i in rotation_axes:
                axis = task_frame[:, i - 3]
                if np.linalg.norm(np.cross(axis, desired[:, 2])) < 1e-6:
                    continue  # a rotation about the tool axis does not move it
                angles = lower[i] + sweep * (upper[i] - lower[i])
                tips = [target + TOOL_AXIS_LENGTH * (pin.exp3(a * axis) @ desired[:, 2]) for a in angles]
                arcs.append(np.array([target, *tips, target]))
            rr.log(
                f"{world}/bound/tool_axis_arcs",
                rr.LineStrips3D(arcs, radii=0.0015, colors=[_BOUND]),
                recording=recording,
            )


def log_trajectory(
    prefix: str,
    trajectory: Trajectory,
    kinematics: Kinematics,
    *,
    free_axes: Sequence[str] = (),
    path_points: FloatArray | None = None,
    task_frame: FloatArray | None = None,
    critical_fraction: float | None = None,
    frame_period: float = FRAME_PERIOD,
    recording: rr.RecordingStream | None = None,
) -> None:
    """Log one run under ``prefix`` (see the module docstring for the entities).

    Args:
        prefix: Entity path prefix, e.g. ``"paper/ry"``.
        trajectory: The run (a :class:`~bfr_gym.control.rollout.Rollout` or anything with its arrays).
        kinematics: Kinematics of the robot that ran it (its tool length sets the TCP); its cache is untouched.
        free_axes: Free directions of the run, names from :data:`~bfr_gym.control.region.AXIS_NAMES`.
        path_points: Desired path to draw, world [m], shape (M, 3); default ``trajectory.target_position``
            (which stops where the run stopped).
        task_frame: Constant rotation world-from-task the deviations are expressed in, (3, 3); default
            world axes. Path-dependent task frames are not supported here.
        critical_fraction: ``a`` of eq. (13); when given, ``+-a`` lines are added to the joint plot.
        frame_period: Period of the 3-D frames [s], > 0.
        recording: Stream to log to; default the current one.

    Raises:
        ConfigurationError: for arrays of the wrong shape, unknown axes or a non-positive ``frame_period``.
    """
    _check_shapes(trajectory)
    if not (np.isfinite(frame_period) and frame_period > 0.0):
        raise ConfigurationError(f"frame_period must be a positive number of seconds, got {frame_period!r}")
    free = _free_mask(free_axes)
    frame = np.eye(3) if task_frame is None else np.asarray(task_frame, dtype=float)
    if frame.shape != (3, 3):
        raise ConfigurationError(f"task_frame must be a rotation matrix of shape (3, 3), got {frame.shape}")
    path = trajectory.target_position if path_points is None else np.asarray(path_points, dtype=float)
    frames = frame_indices(trajectory.time, frame_period)
    _log_static(prefix, trajectory, free, path, frame, critical_fraction, frames, recording)
    _log_series(prefix, trajectory, kinematics.position_limits()[1], free, recording)
    _log_frames(prefix, trajectory, kinematics, free, frame, frames, recording)


def trajectory_view(prefix: str, title: str) -> rrb.Horizontal:
    """The views of one run logged by :func:`log_trajectory`: the 3-D scene beside the joint and deviation
    plots, as one container named ``title`` (a tab of :func:`blueprint`, or part of a larger layout)."""
    return rrb.Horizontal(
        rrb.Spatial3DView(origin=f"{prefix}/world", name=f"{title}: 3-D"),
        rrb.Vertical(
            rrb.TimeSeriesView(
                origin=f"{prefix}/joints", name="q_i / q_max_i", axis_y=rrb.ScalarAxis(range=(-1.05, 1.05))
            ),
            rrb.TimeSeriesView(origin=f"{prefix}/deviation/position", name="position deviation [m]"),
            rrb.TimeSeriesView(origin=f"{prefix}/deviation/rotation", name="rotation deviation [rad]"),
        ),
        column_shares=[3, 2],
        name=title,
    )


def blueprint(prefixes: Sequence[str], names: Sequence[str] | None = None) -> rrb.Blueprint:
    """Viewer layout: one tab per prefix with the 3-D scene beside the joint and deviation plots.

    Args:
        prefixes: Entity prefixes passed to :func:`log_trajectory`, at least one.
        names: Tab titles, same length as ``prefixes``; default the prefixes.
    """
    if not prefixes:
        raise ConfigurationError("blueprint needs at least one entity prefix")
    titles = list(prefixes) if names is None else list(names)
    if len(titles) != len(prefixes):
        raise ConfigurationError(f"got {len(titles)} names for {len(prefixes)} prefixes")
    tabs = [trajectory_view(p, title) for p, title in zip(prefixes, titles, strict=True)]
    return rrb.Blueprint(
        rrb.Tabs(*tabs),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="expanded", timeline=TIMELINE),
    )
