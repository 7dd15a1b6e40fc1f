"""The bounded-functional-redundancy controller: eqs. (5)-(12) tied to a robot, a path and a region."""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bfr_gym.control import loop, step
from bfr_gym.control.inputs import Gains, KernelInputs, TaskSampler, workspace
from bfr_gym.control.region import FreeRegion
from bfr_gym.errors import ConfigurationError, InputError
from bfr_gym.paths import Timing
from bfr_gym.robot.chain import CompiledRobot, compiled_robot
from bfr_gym.robot.kinematics import Kinematics
from bfr_gym.validation import finite_array, real_array

FloatArray = NDArray[np.float64]
#: Largest deviation a non-free axis may have (x, y, z [m], rx, ry, rz [rad]) before the exact check of the
#: next pose scales ``qdot_n`` back, as it does at a free axis's bound.
DEFAULT_TRACKING_TOLERANCE = 1e-3
#: Time the loop's sampled task covers at once [s].
WINDOW = 1.0


@dataclass(frozen=True)
class ControlStep:
    """One control step's command and what the controller knew when it chose it.

    Attributes:
        joint_velocity: ``qdot_c`` to apply for one period [rad/s], shape (7,).
        progress: Path parameter ``s`` of the target.
        error: ``e`` (eq. 7) in the task frame [m, rad], shape (6,); the deviation is ``-error``.
        bound_lower, bound_upper: Deviation bounds [m, rad], shape (6,), 0 in non-free directions.
        self_motion_scale: Fraction of ``qdot_n`` kept, in [0, 1]: < 1 when velocity limits or the bound
            check required scaling it back.
        task_velocity_limited: True when the task part alone exceeded a joint velocity limit: the dead-zone
            pull-back of the free directions was reduced first and, if that was not enough, the whole
            command was scaled down (the path is then followed more slowly).
        predicted_violation: How far the predicted next deviation exceeds its bound even without any
            self-motion [m, rad]; 0 whenever the guarantee's assumptions hold.
        limit_reached: 0-based indices of joints that this command would take to or past a position limit.
    """

    joint_velocity: FloatArray
    progress: float
    error: FloatArray
    bound_lower: FloatArray
    bound_upper: FloatArray
    self_motion_scale: float
    task_velocity_limited: bool
    predicted_violation: float
    limit_reached: tuple[int, ...]


class BoundedRedundancyController:
    """Velocity-level controller that lets ``qdot_n`` use the free-motion region but never leave it.

    Each command is one compiled control step (:mod:`bfr_gym.control.step`): eq. (7) error, rotated into the
    task frame; eq. (12) dead-zone edges, tightened by the bounds' inward rate; eq. (8) dead-zone; eq. (9)
    self-motion; eq. (11) saturation; eq. (10) task command, clamped so the linearised next error stays in the
    next bounds; eq. (5) joint command; then a check of the exact next pose, scaling ``qdot_n`` back when needed.

    **Guarantee.** For the kinematic plant ``q_{k+1} = q_k + dt qdot_c``, any finite ``qdot_n``, and a
    start inside the bounds, every free-direction deviation at every step lies inside its bounds
    (evaluated at that step) within :data:`~bfr_gym.control.safety.CHECK_SLACK`, provided the command without
    self-motion keeps it there. That proviso holds when the bounds move inwards slower than the joint velocity
    limits allow the tool to follow and the robot is away from singularities; where it fails,
    ``ControlStep.predicted_violation`` reports by how much. Tested tolerance: 1e-5 [m, rad].
    Non-free directions track as eq. (6) does (``K_p`` pulls the error to zero), and the same exact check
    keeps each of their deviations within ``tracking_tolerance``: self-motion that would push one out is
    scaled back. The rotation deviation is eq. (7)'s rotation vector in the task frame, so a non-free
    rotation axis is held in those coordinates even when two others are free and deviate by tenths of a
    radian (composing two rotations drags the third component along; the check slows the self-motion
    wherever K_p's pull-back could not keep that within the tolerance).

    Args:
        kinematics: Robot kinematics at the tool-centre point.
        timing: Path and speed along it.
        region: Free axes, bounds and task frame.
        kp: ``K_p`` [1/s], scalar or per axis (6,), each > 0 and ``kp * dt < 1``.
        self_motion_limit: Saturation ``xbar`` of eq. (11) per axis [m/s, rad/s], scalar or (6,), > 0.
        dt: Control period [s].
        tracking_tolerance: Largest deviation of a non-free axis [m, rad], scalar or (6,), > 0; default 1e-3.
        lookahead: How far ahead [s] :attr:`inputs`' task also holds the bounds (the observation's bound rate).

    Any path, timing, bound schedule and task frame run compiled: the task is sampled at the control steps
    (:func:`bfr_gym.control.inputs.sample_task`), a window of :data:`WINDOW` [s] at a time for the loop.

    Raises:
        ConfigurationError: for invalid gains, or bounds the schedule cannot give.
    """

    def __init__(
        self,
        kinematics: Kinematics,
        timing: Timing,
        region: FreeRegion,
        kp: float | ArrayLike = 100.0,
        self_motion_limit: float | ArrayLike = 1.0,
        dt: float = 0.001,
        tracking_tolerance: float | ArrayLike = DEFAULT_TRACKING_TOLERANCE,
        lookahead: float = 0.0,
    ) -> None:
        if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0.0):
            raise ConfigurationError(f"dt must be a positive number of seconds, got {dt!r}")
        gains = Gains(*controller_gains(kp, self_motion_limit, tracking_tolerance, float(dt)), float(dt))
        self._set_up(kinematics, timing, region, gains, lookahead)

    @classmethod
    def with_gains(
        cls, kinematics: Kinematics, timing: Timing, region: FreeRegion, gains: Gains, lookahead: float = 0.0
    ) -> BoundedRedundancyController:
        """The controller for ``gains`` that :func:`controller_gains` has validated already: what an env's reset
        builds (validating them again took a tenth of a reset)."""
        controller = cls.__new__(cls)
        controller._set_up(kinematics, timing, region, gains, lookahead)
        return controller

    def _set_up(
        self, kinematics: Kinematics, timing: Timing, region: FreeRegion, gains: Gains, lookahead: float
    ) -> None:
        self.kinematics = kinematics
        self.timing = timing
        self.region = region
        self.dt = gains.dt
        self.kp, self.self_motion_limit, self.tracking_tolerance = (
            gains.kp,
            gains.self_motion_limit,
            gains.tracking_tolerance,
        )
        self.lower_limits, self.upper_limits = kinematics.position_limits()
        self.velocity_limits = kinematics.velocity_limits()
        self.lookahead = float(lookahead)
        self._robot, self._work = _compiled(kinematics), workspace()
        self._gains = gains
        self._later_task = TaskSampler(timing, region, lookahead)
        self._task: TaskSampler | None = None  # without the lookahead, for compute() and deviation(): made then
        self._window = max(2, round(WINDOW / self.dt))
        #: The compiled step's named inputs (robot, gains, task, scratch) for the loop: see :meth:`inputs_for`.
        self.inputs = self._sampled(0, self._window)

    def _sampled(self, first: int, count: int) -> KernelInputs:
        """Inputs whose task holds control steps ``first`` to ``first + count - 1``, with the later bounds."""
        task = self._later_task(np.arange(first, first + count) * self.dt, first)
        return KernelInputs(self._robot, self._gains, task, self._work)

    def _at(self, times: FloatArray) -> KernelInputs:
        """Inputs whose task holds ``times`` [s] (n,) from row 0."""
        if self._task is None:
            self._task = TaskSampler(self.timing, self.region)
        return KernelInputs(self._robot, self._gains, self._task(times), self._work)

    def inputs_for(self, first_step: int, count: int) -> KernelInputs:
        """:attr:`inputs` with the task sampled at control steps ``first_step`` to ``first_step + count - 1``
        (re-sampled, a window at a time, when they are not)."""
        task = self.inputs.task
        if not task.first <= first_step <= first_step + count <= task.first + task.progress.shape[0]:
            self.inputs = self._sampled(first_step, max(count, self._window))
        return self.inputs

    def deviation(self, q: FloatArray, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Deviation from the path and its bounds at ``(q, t)``: ``(deviation, lower, upper)``, (6,) each
        [m, rad] in the task frame, bounds 0 in non-free directions."""
        return loop.deviation(np.asarray(q, dtype=float), self._at(np.array([float(t)])))

    def compute(self, q: ArrayLike, t: float, null_space_velocity: ArrayLike) -> ControlStep:
        """Joint velocity command for configuration ``q`` (7,) [rad] at time ``t`` [s] with the
        lower-priority joint velocity ``qdot_n`` (7,) [rad/s].

        Raises:
            InputError: for arrays of the wrong shape or with NaN/inf.
        """
        q_ = finite_array("q", q, (7,))
        qdot_n = finite_array("null_space_velocity", null_space_velocity, (7,))
        if not math.isfinite(t):
            raise InputError(f"t must be a finite time [s], got {t!r}")
        inputs = self._at(np.array([float(t), float(t) + self.dt]))
        qdot_c, error, lower, upper, scale, limited, predicted, at_limit = step.compute(q_, qdot_n, inputs)
        s = float(inputs.task.progress[0])
        return ControlStep(qdot_c, s, error, lower, upper, scale, limited, predicted, _indices(at_limit))


#: Each robot's compiled form, made once per :class:`~bfr_gym.robot.kinematics.Kinematics` (an env's resets share it).
_COMPILED: weakref.WeakKeyDictionary[Kinematics, CompiledRobot] = weakref.WeakKeyDictionary()


def _compiled(kinematics: Kinematics) -> CompiledRobot:
    """:func:`bfr_gym.robot.chain.compiled_robot` of ``kinematics``, built on first use (the kernels only read it)."""
    robot = _COMPILED.get(kinematics)
    if robot is None:
        robot = _COMPILED[kinematics] = compiled_robot(kinematics)
    return robot


def controller_gains(
    kp: float | ArrayLike, self_motion_limit: float | ArrayLike, tracking_tolerance: float | ArrayLike, dt: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``K_p`` [1/s], the saturation ``xbar`` [m/s, rad/s] and the tracking tolerance [m, rad], each a scalar
    or (6,), as validated (6,) arrays for control period ``dt`` [s].

    Raises:
        ConfigurationError: unless each is real, finite and > 0, with ``kp * dt < 1``.
    """
    kp_, xbar, tolerance = (
        _per_axis(name, value)
        for name, value in (
            ("kp", kp),
            ("self_motion_limit", self_motion_limit),
            ("tracking_tolerance", tracking_tolerance),
        )
    )
    if np.any(kp_ <= 0.0) or np.any(kp_ * dt >= 1.0):
        raise ConfigurationError(f"kp must be > 0 and kp * dt < 1 (dt = {dt} s) [1/s]; got {kp_.tolist()}")
    if np.any(xbar <= 0.0):
        raise ConfigurationError(f"self_motion_limit must be > 0 [m/s, rad/s], got {xbar.tolist()}")
    if np.any(tolerance <= 0.0):
        raise ConfigurationError(f"tracking_tolerance must be > 0 [m, rad], got {tolerance.tolist()}")
    return kp_, xbar, tolerance


def _per_axis(name: str, value: float | ArrayLike) -> FloatArray:
    """A gain given as a scalar or one value per task axis, as a finite (6,) array."""
    try:
        array = real_array(name, value, np.shape(value))
    except InputError as exc:
        raise ConfigurationError(str(exc)) from exc
    except ValueError as exc:  # numpy refuses a ragged sequence
        raise ConfigurationError(f"{name} must be a scalar or have shape (6,), got {value!r}") from exc
    if array.shape not in ((), (6,)):
        raise ConfigurationError(f"{name} must be a scalar or have shape (6,) (x, y, z, rx, ry, rz), got {array.shape}")
    return np.array(np.broadcast_to(array, (6,)))


def _indices(flags: NDArray[np.bool_]) -> tuple[int, ...]:
    return tuple(int(i) for i in np.flatnonzero(flags)) if flags.any() else ()
