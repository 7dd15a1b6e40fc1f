"""A model-based null-space policy that looks ahead along the path: eq. 13 plus anticipation.

Eq. 13 reacts to a joint only once it is beyond ``a`` of its range, and then the self-motion left is often
too slow for what the path still asks (the failures on RandomLine are joints at their limits). This policy
predicts the configurations the rest of the path will take the arm to if it adds no self-motion
(:func:`bfr_gym.robot.ik.follow_poses` at a few times ahead), measures the smallest joint margin among them
(a soft minimum), and moves along the null vector of the Jacobian in the direction that raises it:

    q̇_n = eq13(q) + K_a · (dm/dσ) · n(q),    m = soft-min over predictions and joints of the margin,

where ``n`` is the unit null vector of the 6 x 7 Jacobian and ``dm/dσ`` the central difference of ``m``
when ``q`` is moved by ``±probe`` along ``n``.

With ``LookaheadConfig.free_axes`` and a task with free axes, the self-motion also steers the free
deviations: ``n`` ranges over an orthonormal basis of the null space of the *constrained* rows ``J_A`` of
the task-frame Jacobian (``7 - m`` directions for ``m`` constrained axes), the added term is
``K_a · Σ_i (dm/dσ_i) n_i`` (the margin's gradient in that space), and the predictions hold each probe's
current free deviation (in the task frame, clipped into ``bound_fraction`` of the future bounds), as the
controller's dead zone does; the controller's saturation (eqs. 9-11) keeps it inside the bounds.

The numbers are compiled (:mod:`agents.policies.lookahead_kernel`); :class:`LookaheadBatch` computes the one-dimensional
rule for many envs in one call (the sub-envs of a native vector env), and the single policy is that batch of one.

It reads the task (the path and its timing, which a controller is given) and the robot model from the env, and
the configuration from the observation; it does not see the simulator's future, unlike :mod:`agents.policies.planner`.
Not learned: a hand-designed reference between eq. 13 and the planner. Its constants were chosen on validation
seeds (agents/policies/README.md).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from agents.policies.baselines import JointLimitAvoidancePolicy
from agents.policies.lookahead_config import Anticipation, BatchAnticipation, LookaheadConfig, horizon_times
from agents.policies.lookahead_kernel import (
    joint_margins,
    null_vector,
    slope_batch,
    slope_into,
    soft_minimum,
)
from bfr_gym.core.rotations import quat_exp, quat_multiply
from bfr_gym.envs.base import BoundedRedundancyEnv
from bfr_gym.envs.observation import SLICES, joint_positions
from bfr_gym.envs.task import Task
from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.chain import compiled_robot, forward_kinematics, tcp_jacobian
from bfr_gym.robot.ik import follow_poses

FloatArray = NDArray[np.float64]
Observation = NDArray[np.float32]


class LookaheadBatch:
    """The one-dimensional rule (module docstring) for many envs of one robot at once, their predictions in one
    compiled call threaded over the envs (:func:`agents.policies.lookahead_kernel.slope_batch`): for each env what
    :class:`LookaheadPolicy` gives, from its observation and task. For the sub-envs of a native vector env.

    Args:
        env: One of the envs (a ``bfr_gym`` env): the robot, its limits and the action scaling, which all
            the envs must share.
        config: Constants, without ``free_axes`` (that rule runs per env, in :class:`LookaheadPolicy`).
    """

    def __init__(self, env: gym.Env[Any, Any], config: LookaheadConfig | None = None) -> None:
        base = env.unwrapped
        if not isinstance(base, BoundedRedundancyEnv):
            raise TypeError(f"the lookahead needs a bfr_gym env, got {type(base).__name__}")
        self.config = config or LookaheadConfig()
        if self.config.free_axes:
            raise ConfigurationError("LookaheadBatch runs the one-dimensional rule; free_axes runs in LookaheadPolicy")
        self.eq13 = JointLimitAvoidancePolicy.for_env(
            env, critical_fraction=self.config.critical_fraction, gain=self.config.eq13_gain
        )
        self.chain = compiled_robot(base.kinematics).chain
        self.lower, self.upper, self.speed = base.lower_limits, base.upper_limits, base.null_space_speed

    def targets(
        self, tasks: Sequence[Task], nows: Sequence[float]
    ) -> tuple[FloatArray, FloatArray, NDArray[np.int64], FloatArray]:
        """Per env the target poses at :func:`horizon_times` from ``nows`` [s]: positions (n, h, 3) [m] and
        quaternions (n, h, 4) (rows past the count are zero), the counts (n,), and the goals (n, 3) [m]."""
        n, h = len(tasks), len(self.config.horizons)
        positions, quats = np.zeros((n, h, 3)), np.zeros((n, h, 4))
        counts, goals = np.zeros(n, dtype=np.int64), np.zeros((n, 3))
        for i, (task, now) in enumerate(zip(tasks, nows, strict=True)):
            times = horizon_times(task.timing, now, self.config.horizons)
            k = counts[i] = len(times)
            _, position, quat, _ = task.timing.sample(np.array([*times, task.timing.duration]))
            positions[i, :k], quats[i, :k], goals[i] = position[:k], quat[:k], position[k]
        return positions, quats, counts, goals

    def analyse(self, observations: NDArray[np.floating], tasks: Sequence[Task]) -> BatchAnticipation:
        """The actions for ``observations`` (n, SIZE) of envs whose current tasks are ``tasks``."""
        obs = np.asarray(observations, dtype=np.float64)
        if obs.ndim != 2 or obs.shape[0] != len(tasks):
            raise ValueError(f"need one observation row per task ({len(tasks)}), got shape {obs.shape}")
        config, n = self.config, obs.shape[0]
        action, _ = self.eq13.predict(observations)
        q = joint_positions(obs, self.lower, self.upper)
        nows = [float(obs[i, SLICES["progress"]][0]) * task.timing.duration for i, task in enumerate(tasks)]
        positions, quats, counts, goals = self.targets(tasks, nows)
        margins, direction, slope = np.zeros((n, positions.shape[1], 7)), np.zeros((n, 7)), np.zeros(n)
        if n == 1:  # one env: no threads to start
            k = counts[0]
            slope[0] = slope_into(
                q[0], self.chain, self.lower, self.upper, positions[0, :k], quats[0, :k], config.probe,
                config.iterations, config.temperature, margins[0, :k], direction[0],
            )  # fmt: skip
        else:
            slope_batch(
                q, self.chain, self.lower, self.upper, positions, quats, counts, config.probe, config.iterations,
                config.temperature, margins, direction, slope,
            )  # fmt: skip
        for i, k in enumerate(counts):
            margins[i, k:] = margins[i, k - 1]
        qdot = config.gain * slope[:, None] * direction
        result: Observation = np.clip(action + qdot / self.speed, -1.0, 1.0).astype(np.float32)
        return BatchAnticipation(result, margins, counts, slope, direction, goals)


class LookaheadPolicy:
    """Eq. 13 plus anticipation (module docstring), with stable-baselines3's ``predict`` signature.

    Args:
        env: The ``bfr_gym`` env (or a wrapper of one) it acts in: each ``predict`` reads that env's current
            task, so use one policy per env and call it on that env's observations.
        config: Constants.
    """

    def __init__(self, env: gym.Env[Any, Any], config: LookaheadConfig | None = None) -> None:
        base = env.unwrapped
        if not isinstance(base, BoundedRedundancyEnv):
            raise TypeError(f"LookaheadPolicy needs a bfr_gym env, got {type(base).__name__}")
        self.env, self.config = base, config or LookaheadConfig()
        self.batch = LookaheadBatch(env, dataclasses.replace(self.config, free_axes=False))
        batch = self.batch  # the eq. 13 prior, chain and limits are the batch's
        self.eq13, self.chain, self.lower, self.upper = batch.eq13, batch.chain, batch.lower, batch.upper

    def predict(
        self, observation: Observation, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[Observation, Any]:
        return self.analyse(observation).action, state

    def analyse(self, observation: Observation) -> Anticipation:
        """The action for ``observation`` and what it was computed from (for learned residuals on top)."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim != 1:
            raise ValueError(f"LookaheadPolicy acts on one observation of its env, got shape {obs.shape}")
        if self.env.task is None:
            raise gym.error.ResetNeeded("reset the env before asking LookaheadPolicy for an action")
        if self.config.free_axes and self.steered().any():
            action, _ = self.eq13.predict(observation)
            q = joint_positions(obs, self.lower, self.upper)
            now = float(obs[SLICES["progress"]][0]) * self.env.task.timing.duration
            basis, free_rows = self.free_directions(q, now)
            margins, slope, direction = self.free_gradient(q, now, basis)
            qdot = self.config.gain * slope * direction + self.keep_in(q, now, basis, free_rows)
            result: Observation = np.clip(action + qdot / self.env.null_space_speed, -1.0, 1.0).astype(np.float32)
            return Anticipation(action=result, margins=margins, slope=slope, direction=direction)
        found = self.batch.analyse(np.asarray(observation)[None], [self.env.task])
        k = found.counts[0]
        return Anticipation(found.action[0], found.margins[0, :k], float(found.slope[0]), found.direction[0])

    def null_vector(self, q: FloatArray) -> FloatArray:
        """Unit vector (7,) spanning the null space of the TCP Jacobian at ``q`` (sign immaterial)."""
        return null_vector(q, self.chain)

    def predicted_margin(self, q: FloatArray, now: float) -> float:
        """Soft minimum of the joint margins (1 at mid-range, 0 at a limit, negative beyond) of the
        configurations the path from time ``now`` [s] on takes the arm to from ``q`` without self-motion."""
        return self.soft_minimum(self.joint_margins(self.predicted_configurations(q, now)))

    def predicted_configurations(self, q: FloatArray, now: float) -> FloatArray:
        """(k, 7) configurations at the distinct times ``min(now + horizon, end)``, in time order [rad]."""
        assert self.env.task is not None, "reset the env first"
        positions, quats, counts, _ = self.batch.targets([self.env.task], [now])
        k = counts[0]
        return follow_poses(self.env.kinematics, positions[0, :k], quats[0, :k], q, self.config.iterations)

    def joint_margins(self, configurations: FloatArray) -> FloatArray:
        """Per joint margin of each configuration: 1 at mid-range, 0 at a limit, negative beyond."""
        return joint_margins(configurations, self.lower, self.upper)

    def soft_minimum(self, margins: FloatArray) -> float:
        """Soft minimum (the configured temperature) over all entries of ``margins``."""
        return soft_minimum(margins, self.config.temperature)

    # -- free axes: the null space of the constrained rows, and predictions that hold the free deviation --

    def steered(self) -> NDArray[np.bool_]:
        """Which task axes (6,) the free-axes rule steers: the task's free axes, less the position ones unless
        ``steer_positions``."""
        assert self.env.task is not None, "reset the env first"
        mask = self.env.task.region.mask.copy()
        if not self.config.steer_positions:
            mask[:3] = False
        return mask

    def free_directions(self, q: FloatArray, now: float) -> tuple[FloatArray, FloatArray]:
        """Orthonormal basis (7 - m, 7) of the null space of the ``m`` constrained (not :meth:`steered`) rows of
        the task-frame TCP Jacobian at ``q`` [rad] and time ``now`` [s] (the joint motions that leave the
        constrained axes be), and the steered rows (6 - m, 7)."""
        assert self.env.task is not None, "reset the env first"
        region = self.env.task.region
        p, _, joint_positions, joint_axes = forward_kinematics(q, self.chain)
        world = tcp_jacobian(p, joint_positions, joint_axes)
        frame_t = region.frame(self.env.task.timing.target(now)[0]).T  # task from world
        task_rows = np.vstack([frame_t @ world[:3], frame_t @ world[3:]])
        steered = self.steered()
        constrained = task_rows[~steered]
        m = constrained.shape[0]
        basis: FloatArray = np.linalg.svd(constrained)[2][m:] if m else np.eye(7)
        return basis, task_rows[steered]

    def keep_in(self, q: FloatArray, now: float, basis: FloatArray, free_rows: FloatArray) -> FloatArray:
        """Joint velocity (7,) [rad/s] in the span of ``basis`` (d, 7) whose free-axis motion (``free_rows``
        (k, 7)) is the pull-back of ``LookaheadConfig.keep_fraction`` (zero inside that region)."""
        config = self.config
        if config.keep_gain <= 0.0:
            return np.zeros(7)
        assert self.env.task is not None, "reset the env first"
        timing, region = self.env.task.timing, self.env.task.region
        steered = self.steered()[region.indices]  # of the free axes
        deviation = self.deviation(q, now)[region.indices][steered]
        later = min(now + config.keep_horizon, timing.duration)
        lower, upper = (bound[steered] for bound in region.bounds(timing.target(later)[0], later))
        c = config.keep_fraction
        velocity = -config.keep_gain * (deviation - np.clip(deviation, c * lower, c * upper))
        if not np.any(velocity):
            return np.zeros(7)
        joint: FloatArray = basis.T @ np.linalg.lstsq(free_rows @ basis.T, velocity, rcond=1e-6)[0]
        return joint

    def free_gradient(self, q: FloatArray, now: float, basis: FloatArray) -> tuple[FloatArray, float, FloatArray]:
        """``(margins (k, 7), slope [1/rad], unit direction (7,))`` of the soft-minimum margin's gradient in the
        span of ``basis`` (d, 7), by central differences (``±probe``) along each basis vector."""
        probe, gradient, total = self.config.probe, np.zeros(7), None
        for basis_vector in basis:
            plus = self.held_margins(q + probe * basis_vector, now)
            minus = self.held_margins(q - probe * basis_vector, now)
            gradient += (self.soft_minimum(plus) - self.soft_minimum(minus)) / (2.0 * probe) * basis_vector
            total = 0.5 * (plus + minus) if total is None else total
        assert total is not None
        slope = float(np.linalg.norm(gradient))
        direction: FloatArray = gradient / slope if slope > 0.0 else np.zeros(7)
        return total, slope, direction

    def held_margins(self, q: FloatArray, now: float) -> FloatArray:
        """Joint margins (k, 7) of :meth:`held_configurations`."""
        return self.joint_margins(self.held_configurations(q, now))

    def deviation(self, q: FloatArray, now: float) -> FloatArray:
        """Deviation of the TCP at ``q`` [rad] from the target at ``now`` [s], (6,) [m, rad], task frame: the
        env's controller's (``info["deviation"]``)."""
        if self.env.controller is None:
            raise gym.error.ResetNeeded("reset the env before asking LookaheadPolicy for an action")
        return self.env.controller.deviation(q, now)[0]

    def held_configurations(self, q: FloatArray, now: float) -> FloatArray:
        """Configurations (k, 7) [rad] as :meth:`predicted_configurations`, towards targets that keep ``q``'s
        current free deviation (clipped into ``bound_fraction`` of each future bound; the constrained ones 0)."""
        assert self.env.task is not None, "reset the env first"
        timing, region = self.env.task.timing, self.env.task.region
        deviation = self.deviation(q, now)[region.indices]
        times = np.array(horizon_times(timing, now, self.config.horizons))
        s, positions, quats, _ = timing.sample(times)
        lower, upper = region.sample_bounds(s, times)
        held = np.zeros((times.shape[0], 6))
        held[:, region.indices] = np.clip(
            deviation, self.config.bound_fraction * lower, self.config.bound_fraction * upper
        )
        frames = region.sample_frames(s)
        positions = positions + np.einsum("kij,kj->ki", frames, held[:, :3])
        turn = quat_exp(np.einsum("kij,kj->ki", frames, held[:, 3:]))
        configurations: FloatArray = follow_poses(
            self.env.kinematics, positions, quat_multiply(turn, quats), q, self.config.iterations
        )
        return configurations
