"""The compiled control step's inputs as named data, built in one place (:class:`TaskSampler`, used by the
controller's ``inputs_for``).

A controller's inputs are named tuples of arrays: the robot (:class:`~bfr_gym.robot.chain.CompiledRobot`), the
gains, the task sampled at each control step (:class:`TaskSamples`: any path, timing, bounds and task frame)
and the scratch memory. The step allocates nothing: its scratch is one flat array cut into
the named fields of :data:`_LAYOUT` (at 7 x 6 sizes, allocations cost as much as the arithmetic), after the
linear algebra's own scratch. It also caches forward kinematics for the two configurations seen last: the exact
check of the next pose is the next step's kinematics and the env's measurement, so the common step evaluates the
chain once.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bfr_gym.control.region import FreeRegion
from bfr_gym.core.jit import borrowed, jit
from bfr_gym.core.linalg import SCRATCH_SIZE
from bfr_gym.paths import Timing
from bfr_gym.robot.chain import FK_SIZE, CompiledRobot

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class Gains(NamedTuple):
    """Attributes: ``kp`` ``K_p`` [1/s], ``self_motion_limit`` the saturation ``xbar`` of eq. (11) [m/s, rad/s],
    ``tracking_tolerance`` of the non-free axes [m, rad], each (6,); ``dt`` the control period [s]."""

    kp: FloatArray
    self_motion_limit: FloatArray
    tracking_tolerance: FloatArray
    dt: float


class TaskSamples(NamedTuple):
    """The task at consecutive control steps ``first, first + 1, ...`` (time ``k dt``): what the step reads,
    whatever the path, its timing, bounds and task frame.

    Attributes:
        first: Control step of row 0.
        progress: Path parameter ``s`` (n,).
        position: ``p_d`` [m] (n, 3). quat: ``Q_d`` (w, x, y, z) (n, 4). velocity: ``v_d`` [m/s, rad/s] (n, 6),
            world axes.
        frame_t: Task frame transposed (task from world) (n, 3, 3).
        error_lower, error_upper: Bounds on ``e = -deviation`` of the free axes [m, rad] (n, k).
        later_error_lower, later_error_upper: The same ``lookahead`` seconds later (n, k).
        remaining: ``p(1) - p(s)`` [m] (n, 3), world axes.
        free, constrained: Indices of the free and the non-free axes, (k,) and (6 - k,).
    """

    first: int
    progress: FloatArray
    position: FloatArray
    quat: FloatArray
    velocity: FloatArray
    frame_t: FloatArray
    error_lower: FloatArray
    error_upper: FloatArray
    later_error_lower: FloatArray
    later_error_upper: FloatArray
    remaining: FloatArray
    free: IntArray
    constrained: IntArray


class TaskSampler:
    """Samples one controller's task (:class:`TaskSamples`) at given times; what does not change is kept.

    Args:
        timing: Path and its timing.
        region: Free axes, bounds and task frame.
        lookahead: How far ahead the later bounds are [s].
    """

    def __init__(self, timing: Timing, region: FreeRegion, lookahead: float = 0.0) -> None:
        self.timing, self.region, self.lookahead = timing, region, float(lookahead)
        self._end = timing.path.sample(np.ones(1))[0][0]
        self._free = np.array(region.indices, dtype=np.int64)
        self._constrained = np.flatnonzero(~region.mask).astype(np.int64)
        frame = region.constant_frame
        self._frame_t = None if frame is None else np.ascontiguousarray(frame.T)

    def __call__(self, times: ArrayLike, first: int = 0) -> TaskSamples:
        """The task at ``times`` (n,) [s]: control steps ``first, first + 1, ...`` for the loop.

        Raises:
            ConfigurationError: if the bound schedule returns impossible bounds.
        """
        times = np.asarray(times, dtype=np.float64)
        timing, region = self.timing, self.region
        s, position, quat, velocity = timing.sample(times)
        lower, upper = region.sample_bounds(s, times)
        later_lower, later_upper = lower, upper
        if self.lookahead != 0.0:
            later_times = times + self.lookahead
            later_lower, later_upper = region.sample_bounds(timing.sample_progress(later_times), later_times)
        frame_t = np.empty((times.shape[0], 3, 3))
        if self._frame_t is not None:
            frame_t[:] = self._frame_t
        else:
            frame_t[:] = np.swapaxes(region.sample_frames(s), 1, 2)
        return TaskSamples(
            first=first,
            progress=_c_order(s),
            position=_c_order(position),
            quat=_c_order(quat),
            velocity=_c_order(velocity),
            frame_t=frame_t,
            error_lower=_c_order(-upper),
            error_upper=_c_order(-lower),
            later_error_lower=_c_order(-later_upper),
            later_error_upper=_c_order(-later_lower),
            remaining=_c_order(self._end - position),
            free=self._free,
            constrained=self._constrained,
        )


def _c_order(array: FloatArray) -> FloatArray:
    """``array`` in C order (a path may sample in another): each other layout compiles the loop again (~40 s)."""
    return np.ascontiguousarray(array)


def sample_task(
    timing: Timing, region: FreeRegion, times: ArrayLike, first: int = 0, lookahead: float = 0.0
) -> TaskSamples:
    """:class:`TaskSamples` at ``times`` (n,) [s] (control steps ``first, first + 1, ...``); the later bounds
    ``lookahead`` [s] ahead (:class:`TaskSampler` once)."""
    return TaskSampler(timing, region, lookahead)(times, first)


class KernelInputs(NamedTuple):
    """Everything the compiled step reads, and its scratch (:func:`workspace`), one per controller."""

    robot: CompiledRobot
    gains: Gains
    task: TaskSamples
    work: FloatArray


_CACHE_SLOTS = 2
_SLOT_SIZE = 7 + FK_SIZE  # q, then the chain's output
_LAYOUT = (
    ("cache", _CACHE_SLOTS * _SLOT_SIZE),
    ("cache_state", 3),  # slot 0 valid, slot 1 valid, slot used last
    ("error", 6), ("v_d", 6), ("jac", 42), ("pinv", 42), ("pinv_a", 42),
    ("xbar", 6),
    ("error_hat", 6), ("saturated", 6), ("lowest", 6), ("highest", 6),
    ("null_projected", 7), ("task_velocity", 6), ("candidate", 7), ("q_next", 7), ("excess", 6),
    ("correction", 6), ("temp6", 6), ("temp7", 7), ("quat", 4), ("world_error", 6), ("rows", 42),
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
XBAR = _OFFSETS["xbar"]
ERROR_HAT, SATURATED, LOWEST, HIGHEST = (_OFFSETS[n] for n in ("error_hat", "saturated", "lowest", "highest"))
NULL, TASK_V, CANDIDATE, Q_NEXT, EXCESS = (
    _OFFSETS[n] for n in ("null_projected", "task_velocity", "candidate", "q_next", "excess")
)
CORRECTION, TEMP6, TEMP7, QUAT = (_OFFSETS[n] for n in ("correction", "temp6", "temp7", "quat"))
WORLD_ERROR, ROWS = _OFFSETS["world_error"], _OFFSETS["rows"]
CACHE_SLOTS, SLOT_SIZE = _CACHE_SLOTS, _SLOT_SIZE


def workspace() -> FloatArray:
    """Scratch memory of one controller, (WORKSPACE_SIZE,). It holds the kinematics cache, keyed by
    configuration only, so it must not be shared between controllers of different robots or tools."""
    return np.zeros(WORKSPACE_SIZE)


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
        TaskSamples(
            task.first, borrowed(task.progress), borrowed(task.position), borrowed(task.quat),
            borrowed(task.velocity), borrowed(task.frame_t), borrowed(task.error_lower), borrowed(task.error_upper),
            borrowed(task.later_error_lower), borrowed(task.later_error_upper), borrowed(task.remaining),
            borrowed(task.free), borrowed(task.constrained),
        ),
        borrowed(inputs.work),
    )  # fmt: skip


@jit
def row_of(first: int, rows: int, step: int) -> int:
    """The row of control step ``step`` in a task of ``rows`` rows from step ``first``, held at the first or last
    row outside them."""
    row: int = min(max(step - first, 0), rows - 1)
    return row
