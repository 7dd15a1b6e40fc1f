"""The bounded-functional-redundancy controller: eqs. (5)-(12) tied to a robot, a path and a region."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bfr_gym.control import equations as eq
from bfr_gym.control import fast, safety
from bfr_gym.control.linalg import damped_pseudo_inverse
from bfr_gym.control.region import ConstantBounds, FreeRegion, GoalShrinkingBounds
from bfr_gym.control.rotations import quat_from_matrix
from bfr_gym.control.safety import CHECK_SLACK, NEWTON_CORRECTIONS, SCALE_BISECTION_STEPS
from bfr_gym.errors import ConfigurationError, InputError
from bfr_gym.paths import LinePath, PathTiming
from bfr_gym.robot import lwr4
from bfr_gym.robot.kinematics import Kinematics
from bfr_gym.validation import finite_array, real_array

FloatArray = NDArray[np.float64]
#: Largest deviation a non-free axis may have (x, y, z [m], rx, ry, rz [rad]) before the exact check of the
#: next pose scales ``qdot_n`` back, as it does at a free axis's bound.
DEFAULT_TRACKING_TOLERANCE = 1e-3
#: chain, limits, gains, task, frame_t, caps, free, constrained, workspace: see :mod:`bfr_gym.control.fast`.
_Packed = tuple[
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    NDArray[np.int64],
    NDArray[np.int64],
    FloatArray,
]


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

    Per step: eq. (7) error, rotated into the task frame; eq. (12) dead-zone edges, tightened by the
    bounds' inward rate; eq. (8) dead-zone; eq. (9) self-motion; eq. (11) saturation; eq. (10) task
    command, clamped so the linearised next error stays in the next bounds; eq. (5) joint command;
    then a check of the exact next pose, scaling ``qdot_n`` back when needed.

    **Guarantee.** For the kinematic plant ``q_{k+1} = q_k + dt qdot_c``, any finite ``qdot_n``, and a
    start inside the bounds, every free-direction deviation at every step lies inside its bounds
    (evaluated at that step) within :data:`CHECK_SLACK`, provided the command without self-motion
    keeps it there. That proviso holds when the bounds move inwards slower than the joint velocity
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
        implementation: ``"auto"`` uses the compiled twin in :mod:`bfr_gym.control.fast` for tasks it
            supports (line paths, constant or goal-shrinking bounds, constant task frame) and this
            module's reference code otherwise; ``"reference"`` always uses the reference.
        tracking_tolerance: Largest deviation of a non-free axis [m, rad], scalar or (6,), > 0; default 1e-3.
    """

    def __init__(
        self,
        kinematics: Kinematics,
        timing: PathTiming,
        region: FreeRegion,
        kp: float | ArrayLike = 100.0,
        self_motion_limit: float | ArrayLike = 1.0,
        dt: float = 0.001,
        implementation: str = "auto",
        tracking_tolerance: float | ArrayLike = DEFAULT_TRACKING_TOLERANCE,
    ) -> None:
        if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0.0):
            raise ConfigurationError(f"dt must be a positive number of seconds, got {dt!r}")
        self.kinematics = kinematics
        self.timing = timing
        self.region = region
        self.dt = float(dt)
        self.kp, self.self_motion_limit, self.tracking_tolerance = controller_gains(
            kp, self_motion_limit, tracking_tolerance, self.dt
        )
        self.lower_limits, self.upper_limits = kinematics.position_limits()
        self.velocity_limits = kinematics.velocity_limits()
        self._free = region.indices
        self._constrained = np.flatnonzero(~region.mask)
        if implementation not in ("auto", "reference"):
            raise ConfigurationError(f"implementation must be 'auto' or 'reference', got {implementation!r}")
        #: Arrays for :mod:`bfr_gym.control.fast` (chain, limits, gains, task, frame_t, caps, free,
        #: constrained, and the kernels' scratch and kinematics cache), or None when the reference
        #: implementation is used.
        self.packed = self._pack_for_fast_path() if implementation == "auto" else None
        #: ``"fast"`` (compiled, :mod:`bfr_gym.control.fast`) or ``"reference"`` (this module's numpy code).
        self.implementation = "reference" if self.packed is None else "fast"

    def _pack_for_fast_path(self) -> _Packed | None:
        """Arrays for :mod:`bfr_gym.control.fast`, or None when the task is not one it handles."""
        path, schedule, frame = self.timing.path, self.region.schedule, self.region.constant_frame
        if not isinstance(path, LinePath) or frame is None:
            return None
        if isinstance(schedule, GoalShrinkingBounds):
            same_path = isinstance(schedule.path, LinePath) and (
                np.array_equal(schedule.path.start, path.start) and np.array_equal(schedule.path.end, path.end)
            )
            if not same_path:
                return None
            lower, upper, gain, shrink = schedule.lower_cap, schedule.upper_cap, schedule.gain, 1.0
        elif isinstance(schedule, ConstantBounds):
            lower, upper, gain, shrink = schedule.lower, schedule.upper, 0.0, 0.0
        else:
            return None
        tcp = lwr4.FLANGE_OFFSET + (self.kinematics.tool_length if self.kinematics.frame == "tcp" else 0.0)
        limits = np.vstack([self.velocity_limits, self.lower_limits, self.upper_limits])
        gains = np.vstack([self.kp, self.self_motion_limit, self.tracking_tolerance])
        task = np.concatenate(
            [path.start, path.end - path.start, path.quat, [self.timing.duration, gain, shrink, self.dt]]
        )
        caps = np.vstack([np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)]).reshape(2, self.region.k)
        chain, frame_t = fast.chain(tcp), frame.T.copy()
        return chain, limits, gains, task, frame_t, caps, self._free, self._constrained, fast.workspace()

    # -- helpers shared by the command and the measurement -------------------------------------------

    def _error_bounds(self, s: float, t: float) -> tuple[FloatArray, FloatArray]:
        """Free-direction bounds on ``e = -deviation`` [m, rad], (k,) each."""
        lower, upper = self.region.bounds(s, t)
        return -upper, -lower

    def _task_error(self, position: FloatArray, rotation: FloatArray, t: float) -> tuple[float, FloatArray]:
        """Path parameter and eq. (7) error in the task frame at time ``t`` [m, rad], (6,)."""
        s, p_d, quat_d, _ = self.timing.target(t)
        error = eq.pose_error(p_d, quat_d, position, quat_from_matrix(rotation))
        frame_t = self.region.frame(s).T
        return s, np.concatenate([frame_t @ error[:3], frame_t @ error[3:]])

    def deviation(self, q: FloatArray, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Deviation from the path and its bounds at ``(q, t)``: ``(deviation, lower, upper)``, (6,) each
        [m, rad] in the task frame, bounds 0 in non-free directions."""
        if self.packed is not None:
            chain, _, _, task, frame_t, caps, free, _, work = self.packed
            return fast.deviation(np.asarray(q, dtype=float), float(t), chain, task, frame_t, caps, free, work)
        position, rotation = self.kinematics.pose_at(q)
        s, error = self._task_error(position, rotation, t)
        lower, upper = np.zeros(6), np.zeros(6)
        lower[self._free], upper[self._free] = self.region.bounds(s, t)
        return -error, lower, upper

    # -- the control law ------------------------------------------------------------------------------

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
        if self.packed is not None:
            qdot_c, s, error, lower, upper, scale, limited, predicted, at_limit = fast.compute(
                q_, float(t), qdot_n, *self.packed
            )
            return ControlStep(qdot_c, s, error, lower, upper, scale, limited, predicted, _indices(at_limit))
        return self._compute_reference(q_, t, qdot_n)

    def _compute_reference(self, q_: FloatArray, t: float, qdot_n: FloatArray) -> ControlStep:
        """The specification: eqs. (5)-(12) and the checks of :mod:`bfr_gym.control.safety` in numpy."""
        dt, free, kp_free = self.dt, self._free, self.kp[self._free]

        kin = self.kinematics
        kin.update(q_)
        s, error = self._task_error(kin.position(), kin.rotation(), t)
        _, _, _, v_world = self.timing.target(t)
        frame_t = self.region.frame(s).T
        v_d = np.concatenate([frame_t @ v_world[:3], frame_t @ v_world[3:]])
        jacobian_world = kin.jacobian()
        jacobian = np.vstack([frame_t @ jacobian_world[:3], frame_t @ jacobian_world[3:]])

        s_next = self.timing.progress(t + dt)
        e_lo, e_hi = self._error_bounds(s, t)
        e_lo_next, e_hi_next = self._error_bounds(s_next, t + dt)

        # Eq. (12), with the bounds' inward motion taken off and the saturation shrunk to fit.
        rate_lo, rate_hi = safety.inward_rates(e_lo, e_hi, e_lo_next, e_hi_next, dt)
        xbar = safety.self_motion_limit(e_lo, e_hi, self.self_motion_limit[free], kp_free, rate_lo, rate_hi)
        lower_edge, upper_edge = eq.dead_zone_edges(
            e_lo + rate_lo / kp_free, e_hi - rate_hi / kp_free, -xbar, xbar, kp_free
        )
        lower_edge, upper_edge = safety.collapse_inverted(lower_edge, upper_edge)

        error_hat = error.copy()
        error_hat[free] = eq.dead_zone(error[free], lower_edge, upper_edge)  # eq. (8)

        constrained = jacobian[self._constrained]
        self_motion = eq.free_self_motion(jacobian, constrained, damped_pseudo_inverse(constrained), qdot_n)  # (9)
        saturated = np.zeros(6)
        saturated[free] = eq.saturate(self_motion[free], xbar, -xbar)  # eq. (11)

        jacobian_pinv = damped_pseudo_inverse(jacobian)
        lowest, highest = safety.step_ahead_limits(error[free], v_d[free], e_lo_next, e_hi_next, dt)
        t_next = t + dt

        def command(scale: float, pullback: float = 1.0, correction: FloatArray | None = None) -> FloatArray:
            scaled_error = error_hat.copy()
            scaled_error[free] *= pullback
            task = eq.combined_task_velocity(v_d, self.kp, scaled_error, scale * saturated)  # eq. (10)
            task[free] = np.clip(task[free], lowest, highest)
            if correction is not None:
                task[free] += correction
            return eq.joint_velocity(jacobian_pinv, jacobian, task, scale * qdot_n)  # eq. (5)

        def excess(qdot: FloatArray) -> tuple[FloatArray, float]:
            """Signed amount by which the exact next error leaves its bounds, (k,) [m, rad], and the largest
            of its magnitudes and of the amounts by which non-free axes leave their tracking tolerance."""
            position, rotation = kin.pose_at(q_ + dt * qdot)
            next_error = self._task_error(position, rotation, t_next)[1]
            free_excess = next_error[free] - np.clip(next_error[free], e_lo_next, e_hi_next)
            tracking = np.abs(next_error[self._constrained]) - self.tracking_tolerance[self._constrained]
            return free_excess, max(float(np.abs(free_excess).max(initial=0.0)), float(tracking.max(initial=0.0)))

        def within_speed(qdot: FloatArray) -> bool:
            return bool(np.all(np.abs(qdot) <= self.velocity_limits))

        def feasible(qdot: FloatArray) -> bool:
            return within_speed(qdot) and excess(qdot)[1] <= CHECK_SLACK

        def largest(fits: Callable[[float], bool]) -> float:
            """Largest value in [0, 1], to 2^-10, for which ``fits`` holds (it holds at 0)."""
            low, high = 0.0, 1.0
            for _ in range(SCALE_BISECTION_STEPS):
                middle = 0.5 * (low + high)
                if fits(middle):
                    low = middle
                else:
                    high = middle
            return low

        def newton_corrected(qdot: FloatArray, pullback: float) -> FloatArray:
            """The linearised step-ahead clamp missed by the kinematics' curvature: Newton-correct it."""
            correction = np.zeros(free.size)
            for _ in range(NEWTON_CORRECTIONS):
                correction += excess(qdot)[0] / dt
                candidate = command(0.0, pullback, correction)
                if not within_speed(candidate):
                    break
                qdot = candidate
                if feasible(qdot):
                    break
            return qdot

        scale, qdot_c, task_limited = 1.0, command(1.0), False
        if not feasible(qdot_c):
            scale, qdot_c = 0.0, command(0.0)
            if not within_speed(qdot_c):
                # The task part alone is too fast. The dead-zone pull-back of the free directions is not
                # needed for the bounds (the step-ahead clamp keeps them): give it up first, and only then
                # slow the whole command. Either way, say so.
                task_limited = True
                qdot_c = command(0.0, 0.0)
                if not within_speed(qdot_c):
                    qdot_c = qdot_c / float(np.max(np.abs(qdot_c) / self.velocity_limits))
                elif feasible(qdot_c):
                    qdot_c = command(0.0, largest(lambda pullback: feasible(command(0.0, pullback))))
                else:
                    qdot_c = newton_corrected(qdot_c, 0.0)
            elif feasible(qdot_c):
                scale = largest(lambda fraction: feasible(command(fraction)))
                qdot_c = command(scale)
            else:
                qdot_c = newton_corrected(qdot_c, 1.0)
        predicted = 0.0 if scale == 1.0 else excess(qdot_c)[1]

        q_next = q_ + dt * qdot_c
        at_limit = (q_next >= self.upper_limits) | (q_next <= self.lower_limits)
        bound_lower, bound_upper = np.zeros(6), np.zeros(6)
        bound_lower[free], bound_upper[free] = -e_hi, -e_lo
        return ControlStep(
            joint_velocity=qdot_c,
            progress=s,
            error=error,
            bound_lower=bound_lower,
            bound_upper=bound_upper,
            self_motion_scale=scale,
            task_velocity_limited=task_limited,
            predicted_violation=predicted,
            limit_reached=_indices(at_limit),
        )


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
