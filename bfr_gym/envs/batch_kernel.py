"""The agent step of many kinematic-plant envs in one compiled call, threaded over the envs.

Each env's step is the single env's: :func:`bfr_gym.envs.agent_step.advance_measured` on that env's
:class:`~bfr_gym.control.inputs.KernelInputs`. Only the storage
differs: the envs' sampled tasks are stacked into arrays (:class:`TaskStack`) and each env's inputs are
rebuilt from its rows inside the compiled loop, with the same array types as the single env's, so the same
compiled step runs on the same numbers. Python hands numba one call per agent step instead of one per env (a
typed list of the envs' own inputs would avoid the copies, but setting one item of it from Python took 16 ms
here).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from bfr_gym.control.inputs import WORKSPACE_SIZE, Gains, KernelInputs, TaskSamples
from bfr_gym.core.jit import jit, jit_parallel
from bfr_gym.envs.agent_step import advance_measured
from bfr_gym.envs.measurement import MEASUREMENT_SIZE
from bfr_gym.envs.observation import SIZE
from bfr_gym.robot.chain import CompiledRobot

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


class TaskStack:
    """The sampled task windows of ``n`` envs (:class:`~bfr_gym.control.inputs.TaskSamples`), stacked.

    Row ``i`` holds a copy of env ``i``'s current window; :meth:`load` copies a new one in when the env's
    controller re-samples (once a second of control steps, and at reset). The free-axis arrays of ``k``
    columns are kept flat, so that the first ``rows * k`` entries reshape into the single env's C-ordered
    ``(rows, k)`` array.
    """

    def __init__(self, n: int, rows: int) -> None:
        self.n, self.rows = n, rows
        self.first = np.zeros(n, dtype=np.int64)
        self.progress = np.zeros((n, rows))
        self.position = np.zeros((n, rows, 3))
        self.quat = np.zeros((n, rows, 4))
        self.velocity = np.zeros((n, rows, 6))
        self.frame_t = np.zeros((n, rows, 3, 3))
        self.bounds = np.zeros((4, n, rows * 6))  # error_lower, error_upper, later_error_lower, later_error_upper
        self.remaining = np.zeros((n, rows, 3))
        self.free_count = np.zeros(n, dtype=np.int64)
        self.axes = np.zeros((n, 6), dtype=np.int64)  # free axes, then the constrained ones
        self.work = np.zeros((n, WORKSPACE_SIZE))

    def load(self, i: int, task: TaskSamples) -> None:
        """Copy env ``i``'s window ``task`` into row ``i``.

        Raises:
            ValueError: if ``task`` has another number of rows than the stack (all envs of one vector env
                sample windows of the same length).
        """
        if task.progress.shape[0] != self.rows:
            raise ValueError(f"task window of {task.progress.shape[0]} rows; the stack holds {self.rows}")
        k = task.free.shape[0]
        self.first[i] = task.first
        self.progress[i] = task.progress
        self.position[i], self.quat[i], self.velocity[i] = task.position, task.quat, task.velocity
        self.frame_t[i], self.remaining[i] = task.frame_t, task.remaining
        for b, array in enumerate((task.error_lower, task.error_upper, task.later_error_lower, task.later_error_upper)):
            self.bounds[b, i, : self.rows * k] = array.reshape(-1)
        self.free_count[i] = k
        self.axes[i, :k], self.axes[i, k:] = task.free, task.constrained


class BatchResult(NamedTuple):
    """Per env, what one agent step gave (rows of inactive envs are left as they were).

    Attributes:
        q, qvel: Joint state after the step [rad, rad/s] (n, 7); ``qvel`` is 0 after a stop.
        obs: Observations (n, 62) float32. values: Measurement vectors (n, MEASUREMENT_SIZE).
        done: Control steps executed (n,). joint: 1-based joint at its limit, or 0 (n,).
        exceeded, bound_stop, limited: As :class:`bfr_gym.envs.plant.Advance` (n,). scale_sum: Sum of the
            self-motion scales (n,).
    """

    q: FloatArray
    qvel: FloatArray
    obs: NDArray[np.float32]
    values: FloatArray
    done: IntArray
    joint: IntArray
    exceeded: BoolArray
    bound_stop: BoolArray
    scale_sum: FloatArray
    limited: BoolArray


def empty_result(n: int) -> BatchResult:
    """Output arrays for :func:`advance_batch` for ``n`` envs."""
    return BatchResult(
        np.zeros((n, 7)), np.zeros((n, 7)), np.zeros((n, SIZE), dtype=np.float32), np.zeros((n, MEASUREMENT_SIZE)),
        np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.bool_),
        np.zeros(n, dtype=np.bool_), np.zeros(n), np.zeros(n, dtype=np.bool_),
    )  # fmt: skip


@jit
def _advance_one(
    i: int | np.int64,
    control_step: int,
    qdot_n: FloatArray,
    steps: int,
    tolerance: float,
    robot: CompiledRobot,
    gains: Gains,
    first: IntArray,
    progress: FloatArray,
    position: FloatArray,
    quat: FloatArray,
    velocity: FloatArray,
    frame_t: FloatArray,
    bounds: FloatArray,
    remaining: FloatArray,
    free_count: IntArray,
    axes: IntArray,
    work: FloatArray,
    out: BatchResult,
) -> None:
    """Env ``i``'s step of :func:`advance_batch` (a function of its own, so that numba's parallel transforms
    leave the body alone)."""
    rows, k = progress.shape[1], free_count[i]
    size = rows * k
    task = TaskSamples(
        first[i], progress[i], position[i], quat[i], velocity[i], frame_t[i],
        bounds[0, i, :size].reshape((rows, k)), bounds[1, i, :size].reshape((rows, k)),
        bounds[2, i, :size].reshape((rows, k)), bounds[3, i, :size].reshape((rows, k)),
        remaining[i], axes[i, :k], axes[i, k:],
    )  # fmt: skip
    inputs = KernelInputs(robot, gains, task, work[i])
    q, qdot_c, done, joint, exceeded, stop, scale_sum, limited, obs, values = advance_measured(
        out.q[i], control_step, qdot_n, steps, tolerance, inputs
    )
    out.q[i, :], out.qvel[i, :], out.obs[i, :], out.values[i, :] = q, qdot_c, obs, values
    out.done[i], out.joint[i], out.exceeded[i], out.bound_stop[i] = done, joint, exceeded, stop
    out.scale_sum[i], out.limited[i] = scale_sum, limited


@jit_parallel
def advance_batch(
    active: BoolArray,
    control_step: IntArray,
    qdot_n: FloatArray,
    steps: int,
    tolerance: float,
    robot: CompiledRobot,
    gains: Gains,
    first: IntArray,
    progress: FloatArray,
    position: FloatArray,
    quat: FloatArray,
    velocity: FloatArray,
    frame_t: FloatArray,
    bounds: FloatArray,
    remaining: FloatArray,
    free_count: IntArray,
    axes: IntArray,
    work: FloatArray,
    out: BatchResult,
) -> None:
    """One agent step of every ``active`` env from ``out.q`` at ``control_step`` with ``qdot_n`` (n, 7) held for
    ``steps`` control periods, into ``out``: the single env's loop and measurement, per env in parallel. The task
    arrays are a :class:`TaskStack`'s."""
    for i in numba.prange(active.shape[0]):
        if active[i]:
            _advance_one(  # the parallel loop's index is unsigned: int64 keeps one overload (one compilation)
                np.int64(i), control_step[i], qdot_n[i], steps, tolerance, robot, gains, first, progress, position,
                quat, velocity, frame_t, bounds, remaining, free_count, axes, work, out,
            )  # fmt: skip
