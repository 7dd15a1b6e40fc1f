"""The compiled control step's inputs as named data, built in one place (:func:`kernel_inputs`).

A controller's inputs are four named tuples of arrays: the robot (:class:`~bfr_gym.robot.chain.CompiledRobot`),
the gains, the task and the scratch memory. The step allocates nothing: its scratch is one flat array cut into
the named fields of :data:`_LAYOUT` (at 7 x 6 sizes, allocations cost as much as the arithmetic), after the
linear algebra's own scratch. It also caches forward kinematics for the two configurations seen last: the exact
check of the next pose is the next step's kinematics and the env's measurement, so the common step evaluates the
chain once.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from bfr_gym.control.region import ConstantBounds, FreeRegion, GoalShrinkingBounds
from bfr_gym.core.jit import borrowed, jit
from bfr_gym.core.linalg import SCRATCH_SIZE
from bfr_gym.errors import ConfigurationError
from bfr_gym.paths import LinePath, PathTiming
from bfr_gym.robot.chain import FK_SIZE, CompiledRobot, compiled_robot
from bfr_gym.robot.kinematics import Kinematics

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class Gains(NamedTuple):
    """Attributes: ``kp`` ``K_p`` [1/s], ``self_motion_limit`` the saturation ``xbar`` of eq. (11) [m/s, rad/s],
    ``tracking_tolerance`` of the non-free axes [m, rad], each (6,); ``dt`` the control period [s]."""

    kp: FloatArray
    self_motion_limit: FloatArray
    tracking_tolerance: FloatArray
    dt: float


class LineTask(NamedTuple):
    """A line path at constant speed, its free region and bounds.

    Attributes:
        start: ``P1`` [m] (3,). delta: ``P2 - P1`` [m] (3,). quat: the constant ``Q_d`` (w, x, y, z) (4,).
        duration: Time to reach ``P2`` [s].
        frame_t: Task frame transposed (task from world) (3, 3).
        free, constrained: Indices of the free and the non-free axes, (k,) and (6 - k,).
        lower_cap, upper_cap: Deviation bounds of the free axes [m, rad] (k,).
        bound_gain: Bound per metre of remaining distance when ``shrink`` [1 or rad/m].
        shrink: Bounds ``min(bound_gain ||p(s) - p(1)||, cap)`` instead of the caps.
    """

    start: FloatArray
    delta: FloatArray
    quat: FloatArray
    duration: float
    frame_t: FloatArray
    free: IntArray
    constrained: IntArray
    lower_cap: FloatArray
    upper_cap: FloatArray
    bound_gain: float
    shrink: bool


class KernelInputs(NamedTuple):
    """Everything the compiled step reads, and its scratch (:func:`workspace`), one per controller."""

    robot: CompiledRobot
    gains: Gains
    task: LineTask
    work: FloatArray


_CACHE_SLOTS = 2
_SLOT_SIZE = 7 + FK_SIZE  # q, then the chain's output
_LAYOUT = (
    ("cache", _CACHE_SLOTS * _SLOT_SIZE),
    ("cache_state", 3),  # slot 0 valid, slot 1 valid, slot used last
    ("error", 6), ("v_d", 6), ("jac", 42), ("pinv", 42), ("pinv_a", 42),
    ("e_lo", 6), ("e_hi", 6), ("e_lo_next", 6), ("e_hi_next", 6), ("xbar", 6),
    ("error_hat", 6), ("saturated", 6), ("lowest", 6), ("highest", 6),
    ("null_projected", 7), ("task_velocity", 6), ("candidate", 7), ("q_next", 7), ("excess", 6),
    ("correction", 6), ("temp6", 6), ("temp7", 7), ("quat", 4), ("world_error", 6), ("measure_lo", 6),
    ("measure_hi", 6), ("rows", 42), ("p_d", 3),
)  # fmt: skip
_OFFSETS = {}
_offset = SCRATCH_SIZE
for _name, _size in _LAYOUT:
    _OFFSETS[_name] = (_offset, _offset + _size)
    _offset += _size
WORKSPACE_SIZE = _offset

# Compile-time constants for the views (numba freezes module-level tuples of ints).
CACHE, CACHE_STATE = _OFFSETS["cache"], _OFFSETS["cache_state"]
ERROR, V_D, JAC, PINV, PINV_A = (_OFFSETS[n] for n in ("error", "v_d", "jac", "pinv", "pinv_a"))
E_LO, E_HI, E_LO_NEXT, E_HI_NEXT, XBAR = (_OFFSETS[n] for n in ("e_lo", "e_hi", "e_lo_next", "e_hi_next", "xbar"))
ERROR_HAT, SATURATED, LOWEST, HIGHEST = (_OFFSETS[n] for n in ("error_hat", "saturated", "lowest", "highest"))
NULL, TASK_V, CANDIDATE, Q_NEXT, EXCESS = (
    _OFFSETS[n] for n in ("null_projected", "task_velocity", "candidate", "q_next", "excess")
)
CORRECTION, TEMP6, TEMP7, QUAT = (_OFFSETS[n] for n in ("correction", "temp6", "temp7", "quat"))
WORLD_ERROR, MEASURE_LO, MEASURE_HI = (_OFFSETS[n] for n in ("world_error", "measure_lo", "measure_hi"))
ROWS, P_D = _OFFSETS["rows"], _OFFSETS["p_d"]
CACHE_SLOTS, SLOT_SIZE = _CACHE_SLOTS, _SLOT_SIZE


def workspace() -> FloatArray:
    """Scratch memory of one controller, (WORKSPACE_SIZE,). It holds the kinematics cache, keyed by
    configuration only, so it must not be shared between controllers of different robots or tools."""
    return np.zeros(WORKSPACE_SIZE)


def kernel_inputs(
    kinematics: Kinematics,
    timing: PathTiming,
    region: FreeRegion,
    kp: FloatArray,
    self_motion_limit: FloatArray,
    tracking_tolerance: FloatArray,
    dt: float,
) -> KernelInputs:
    """The compiled step's inputs for a task.

    Raises:
        ConfigurationError: for a task the compiled step cannot run: paths other than :class:`LinePath`,
            bounds other than :class:`ConstantBounds` or :class:`GoalShrinkingBounds` of the same line, or a
            task frame that depends on ``s``.
    """
    path, schedule, frame = timing.path, region.schedule, region.constant_frame
    if not isinstance(path, LinePath):
        raise ConfigurationError(f"the controller runs line paths (LinePath) only, got {type(path).__name__}")
    if frame is None:
        raise ConfigurationError("the controller runs constant task frames only, got a function of s")
    if isinstance(schedule, GoalShrinkingBounds):
        same_path = isinstance(schedule.path, LinePath) and (
            np.array_equal(schedule.path.start, path.start) and np.array_equal(schedule.path.end, path.end)
        )
        if not same_path:
            raise ConfigurationError("GoalShrinkingBounds must shrink towards the end of the controller's own path")
        lower, upper, gain, shrink = schedule.lower_cap, schedule.upper_cap, schedule.gain, True
    elif isinstance(schedule, ConstantBounds):
        lower, upper, gain, shrink = schedule.lower, schedule.upper, 0.0, False
    else:
        raise ConfigurationError(
            f"the controller runs ConstantBounds and GoalShrinkingBounds only, got {type(schedule).__name__}"
        )
    task = LineTask(
        start=np.array(path.start, dtype=float),
        delta=path.end - path.start,
        quat=np.array(path.quat, dtype=float),
        duration=float(timing.duration),
        frame_t=frame.T.copy(),
        free=np.array(region.indices, dtype=np.int64),
        constrained=np.flatnonzero(~region.mask).astype(np.int64),
        lower_cap=np.asarray(lower, dtype=float).reshape(region.k).copy(),
        upper_cap=np.asarray(upper, dtype=float).reshape(region.k).copy(),
        bound_gain=float(gain),
        shrink=shrink,
    )
    gains = Gains(np.array(kp, dtype=float), np.array(self_motion_limit, dtype=float), np.array(tracking_tolerance), dt)
    return KernelInputs(compiled_robot(kinematics), gains, task, workspace())


@jit
def borrow(inputs: KernelInputs) -> KernelInputs:
    """:func:`bfr_gym.core.jit.borrowed` of every array of ``inputs`` (compiled callers only)."""
    robot, gains, task = inputs.robot, inputs.gains, inputs.task
    return KernelInputs(
        CompiledRobot(
            borrowed(robot.chain), borrowed(robot.velocity_limits), borrowed(robot.lower_limits),
            borrowed(robot.upper_limits),
        ),
        Gains(borrowed(gains.kp), borrowed(gains.self_motion_limit), borrowed(gains.tracking_tolerance), gains.dt),
        LineTask(
            borrowed(task.start), borrowed(task.delta), borrowed(task.quat), task.duration, borrowed(task.frame_t),
            borrowed(task.free), borrowed(task.constrained), borrowed(task.lower_cap), borrowed(task.upper_cap),
            task.bound_gain, task.shrink,
        ),
        borrowed(inputs.work),
    )  # fmt: skip
