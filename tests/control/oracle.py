"""Test oracle: the controller's step in plain numpy (pinocchio kinematics, SVD pseudo-inverses).

The library runs one compiled implementation (:mod:`bfr_gym.control.step`); this independent translation
checks it (tests/control/test_step.py) and runs the property tests on tasks the compiled step does not take
(bounds that are arbitrary functions, task frames that depend on ``s``). Not part of the library.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bfr_gym.control.controller import DEFAULT_TRACKING_TOLERANCE, ControlStep, _indices, controller_gains
from bfr_gym.control.region import FreeRegion
from bfr_gym.control.safety import CHECK_SLACK, NEWTON_CORRECTIONS, SCALE_BISECTION_STEPS
from bfr_gym.core.linalg import damped_pseudo_inverse
from bfr_gym.core.rotations import quat_from_matrix
from bfr_gym.errors import ConfigurationError, InputError
from bfr_gym.paths import PathTiming
from bfr_gym.robot.kinematics import Kinematics
from bfr_gym.validation import finite_array
from tests.control import oracle_equations as eq
from tests.control import oracle_safety as safety

FloatArray = NDArray[np.float64]


class ReferenceController:
    """Same interface and results as :class:`~bfr_gym.control.controller.BoundedRedundancyController`, in numpy,
    for any path, bound schedule and task frame."""

    def __init__(
        self,
        kinematics: Kinematics,
        timing: PathTiming,
        region: FreeRegion,
        kp: float | ArrayLike = 100.0,
        self_motion_limit: float | ArrayLike = 1.0,
        dt: float = 0.001,
        tracking_tolerance: float | ArrayLike = DEFAULT_TRACKING_TOLERANCE,
    ) -> None:
        if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0.0):
            raise ConfigurationError(f"dt must be a positive number of seconds, got {dt!r}")
        self.kinematics, self.timing, self.region, self.dt = kinematics, timing, region, float(dt)
        self.kp, self.self_motion_limit, self.tracking_tolerance = controller_gains(
            kp, self_motion_limit, tracking_tolerance, self.dt
        )
        self.lower_limits, self.upper_limits = kinematics.position_limits()
        self.velocity_limits = kinematics.velocity_limits()
        self._free = region.indices
        self._constrained = np.flatnonzero(~region.mask)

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
        position, rotation = self.kinematics.pose_at(q)
        s, error = self._task_error(position, rotation, t)
        lower, upper = np.zeros(6), np.zeros(6)
        lower[self._free], upper[self._free] = self.region.bounds(s, t)
        return -error, lower, upper

    def compute(self, q: ArrayLike, t: float, null_space_velocity: ArrayLike) -> ControlStep:
        """Eqs. (5)-(12) and the safety checks in numpy, as the compiled step computes them."""
        q_ = finite_array("q", q, (7,))
        qdot_n = finite_array("null_space_velocity", null_space_velocity, (7,))
        if not math.isfinite(t):
            raise InputError(f"t must be a finite time [s], got {t!r}")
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
