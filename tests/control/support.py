"""Shared pieces of the controller tests: configurations, paths that start at the robot, a closed loop.

Nothing here is a test; the test modules import it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np
from numpy.typing import NDArray

from bfr_gym.control import BoundedRedundancyController, ControlStep
from bfr_gym.paths import LinePath
from bfr_gym.robot import Kinematics
from bfr_gym.robot.lwr4 import position_limits

FloatArray = NDArray[np.float64]
#: ``qdot_n`` for step ``k`` of a run at configuration ``q``.
NullSpaceInput = Callable[[int, FloatArray], FloatArray]

#: Tolerance of the bound guarantee that the controller's docstring promises [m, rad].
BOUND_TOLERANCE = 1e-5
#: Round-off allowed on the velocity limits [rad/s].
SPEED_TOLERANCE = 1e-9


@cache
def shared_kinematics() -> Kinematics:
    """One Kinematics for all tests of a process (building one is cheap, but hypothesis calls us often)."""
    return Kinematics()


def random_configurations(count: int, seed: int, fraction: float = 1.0) -> FloatArray:
    """Configurations drawn uniformly within ``fraction`` of the joint limits [rad], shape (count, 7)."""
    lower, upper = position_limits()
    return np.random.default_rng(seed).uniform(fraction * lower, fraction * upper, size=(count, 7))


def smallest_singular_value(kinematics: Kinematics, q: FloatArray) -> float:
    kinematics.update(q)
    return float(np.linalg.svd(kinematics.jacobian(), compute_uv=False)[-1])


def path_from(kinematics: Kinematics, q0: FloatArray, direction: FloatArray, length: float) -> LinePath:
    """A line that starts exactly at the TCP pose of ``q0`` and keeps its orientation."""
    kinematics.update(q0)
    start = kinematics.position()
    unit = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    return LinePath(start, start + length * unit, kinematics.quaternion())


@dataclass
class LoopRecord:
    """What a closed-loop run saw, one entry per step (the start excluded)."""

    steps: list[ControlStep]
    deviation: FloatArray  # (N, 6), measured after each step
    bound_lower: FloatArray  # (N, 6)
    bound_upper: FloatArray  # (N, 6)
    q: FloatArray  # (N + 1, 7), the start included
    free: NDArray[np.bool_]
    tracking_tolerance: FloatArray  # (6,)

    @property
    def violation(self) -> FloatArray:
        """Amount by which each step's free-direction deviation left its bounds, or a non-free one its
        tracking tolerance, (N,) [m, rad], >= 0."""
        excess = np.maximum(self.deviation - self.bound_upper, self.bound_lower - self.deviation)
        off_track = np.abs(self.deviation) - self.tracking_tolerance
        result: FloatArray = np.maximum(np.where(self.free, excess, off_track).max(axis=1, initial=0.0), 0.0)
        return result

    @property
    def non_free_deviation(self) -> float:
        return float(np.abs(self.deviation[:, ~self.free]).max(initial=0.0))

    @property
    def joint_velocities(self) -> FloatArray:
        return np.array([step.joint_velocity for step in self.steps])


def run_loop(
    controller: BoundedRedundancyController,
    q0: FloatArray,
    null_space: NullSpaceInput,
    steps: int,
    stop: Callable[[int, FloatArray], bool] | None = None,
) -> LoopRecord:
    """Step the kinematic plant ``q += dt * qdot_c`` and measure the deviation after every step.

    ``stop(k, q)`` ends the run early (before computing the command of step ``k`` at ``q``) when it returns True.
    """
    dt = controller.dt
    q = np.array(q0, dtype=float)
    qs, records, deviations, lowers, uppers = [q.copy()], [], [], [], []
    for k in range(steps):
        if stop is not None and stop(k, q):
            break
        t = k * dt
        step = controller.compute(q, t, null_space(k, q))
        records.append(step)
        q = q + dt * step.joint_velocity
        deviation, lower, upper = controller.deviation(q, t + dt)
        qs.append(q.copy())
        deviations.append(deviation)
        lowers.append(lower)
        uppers.append(upper)
    empty = np.zeros((0, 6))
    return LoopRecord(
        steps=records,
        deviation=np.array(deviations) if deviations else empty,
        bound_lower=np.array(lowers) if lowers else empty,
        bound_upper=np.array(uppers) if uppers else empty,
        q=np.array(qs),
        free=controller.region.mask.copy(),
        tracking_tolerance=controller.tracking_tolerance,
    )
