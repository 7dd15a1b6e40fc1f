"""``bfr_gym/LineTracking-v2``: the paper's case study as an environment."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Final

import numpy as np
from numpy.typing import ArrayLike

from bfr_gym import case_study
from bfr_gym.core.rotations import matrix_from_quat, quat_from_matrix
from bfr_gym.envs.base import BoundedRedundancyEnv
from bfr_gym.envs.task import MAX_SPEED, BoundsSpec, Task, check_in_workspace, make_region
from bfr_gym.errors import ConfigurationError
from bfr_gym.paths import LinePath, PathTiming
from bfr_gym.robot.catalog import ROBOT_NAMES
from bfr_gym.robot.ik import solve_ik_from_any
from bfr_gym.validation import boolean, real_array, real_number

#: Bound caps per axis when none are given: the paper's values (y, not in the paper, like x).
DEFAULT_CAPS: Final = {"x": 0.1, "y": 0.1, "z": 0.05, "rx": 0.2, "ry": 0.4, "rz": 0.6}
#: Distance within which a given start configuration must put the TCP on the path start [m].
START_TOLERANCE: Final = 1e-6
#: Fixed IK seeds tried for the start (after the paper's, :data:`bfr_gym.case_study.START_SEED`) and to show
#: that the goal pose is reachable: the Panda needs about a hundred for the paper's line.
REACH_SEEDS: Final = 256


class LineTrackingEnv(BoundedRedundancyEnv):
    """Follow a straight line with the tool while a policy chooses the null-space velocity.

    ## Description
    Section 5 of Žlajpah & Petrič (2019), *Bounded Self-Motion of Functional Redundant Robots*: a KUKA
    LWR4+ moves its tool from P1 = (0.25, -0.5, 0.4) m to P2 = (0.25, 0.5, 0.4) m at 0.125 m/s, pointing
    down. The task allows bounded deviations in the free axes (``free_axes``); the bounds shrink to zero
    at the goal. The agent outputs the null-space velocity ``qdot_n``; the controller (eqs. 5-12)
    executes it only as far as the bounds allow. With ``free_axes="none"`` and the eq. 13 policy, q4
    reaches its limit (the paper's Fig. 1); with ``"ry"`` or ``"full"`` it completes (Figs. 2, 3).

    ## Action Space
    ``Box(-1, 1, (7,), float32)``: ``qdot_n = clip(action, -1, 1) * null_space_speed`` [rad/s], held for
    one agent period. Default ``null_space_speed``: the joint velocity limits. An action of another shape,
    with NaN/inf, or not of real numbers raises ``ValueError``; huge finite values are clipped.

    ## Observation Space
    ``Box(-1, 1, (62,), float32)``; the table is in :mod:`bfr_gym.envs.observation`: normalised joint
    positions, velocities and margins, progress, deviations normalised by their bounds, bounds, bound
    rates, free-axis flags, remaining path direction, TCP position, target orientation.

    ## Rewards
    Per step ``dt_a (margin * joint_margin - deviation * bound_usage - action * mean(a^2))``; +``success``
    at a successful end, ``failure`` (< 0) on a joint limit, a bound stop, a collision or a missed goal
    (:class:`bfr_gym.envs.reward.RewardWeights`). The terms are in ``info`` (``reward_*``).

    ## Starting State
    ``q0`` if given (its TCP must lie on P1), else the inverse-kinematics solution at P1 nearest to
    :data:`bfr_gym.case_study.START_SEED`. Deterministic: the task does not depend on the seed.

    ## Episode End
    Terminated with ``is_success=True`` once the path's time is over and the pose error is within
    1 mm / 0.01 rad; with ``is_success=False`` when a joint reaches its position limit (as the paper
    aborts), when the next control step would leave a free direction's bounds or a non-free direction's
    tracking tolerance by more than 1e-5 even without self-motion (``info["bound_stop"]``: the path needs
    more than the joint velocity limits there, or the arm is at a singularity, so the controller stops the
    arm rather than break the bound), the robot touches itself or the floor, or the goal is missed 0.5 s
    after the path's end. ``step()`` after termination raises ``gymnasium.error.ResetNeeded``.
    Truncated by ``max_episode_steps`` (250 at 25 Hz).

    ## Arguments
    ``free_axes`` (``"none"``, ``"ry"``, ``"full"`` or names from ``x, y, z, rx, ry, rz``; default
    ``"ry"``), ``bounds`` (symmetric caps (k,) or (lower, upper) [m, rad]; default: the paper's),
    ``shrink_to_goal`` (bounds ``min(2 ||p(s) - p(1)||, cap)``, default True), ``start``, ``end`` [m],
    ``orientation`` (quaternion w, x, y, z), ``speed`` [m/s], ``q0`` [rad], ``robot`` (``"lwr4plus"``,
    ``"iiwa14"``, ``"panda"``, the path of an MJCF file or an ``ArmModel``; default the paper's LWR4+, whose
    start is the paper's; on another robot the first of fixed IK seeds that reaches P1), ``tool_length`` [m]
    (shipped robots only), ``kp``
    [1/s], ``self_motion_limit`` [m/s, rad/s], ``tracking_tolerance`` (largest deviation of a non-free axis,
    scalar or per axis (6,) [m, rad]; default 1e-3), ``null_space_speed`` [rad/s], ``plant`` (``"kinematic"`` or
    ``"dynamic"``), ``feedback`` (dynamic plant: ``"commanded"``, default, or ``"measured"``), ``mass_scale`` and
    ``servo_gain_scale`` (dynamic plant: None, default, or a range ``(low, high)`` in [0.1, 10] of per-episode
    factors drawn from the env's ``np_random`` after the task), ``control_rate`` (>= 500 Hz, default 500),
    ``action_rate`` (default 25 Hz), ``reward_weights``, ``render_mode`` (``"rgb_array"`` or ``"human"``),
    ``render_size`` ((height, width) [pixels]).

    ## Version History
    * v2: the dynamic plant feeds the nominal model's inverse dynamics forward (gravity included, within the
      effort limits) and its servo reference moves within each control period; kwargs ``feedback``,
      ``mass_scale``, ``servo_gain_scale``. Kinematic-plant rollouts are unchanged (the golden rollouts replay).
    * v1: non-free axes held within ``tracking_tolerance`` (1 mm / 1 mrad by default) by the exact check of
      the next pose, reported as ``info["tracking_error"]`` and counted in ``cost``; the dynamic plant's
      joints never exceed their velocity or position limits; every info key has one type in every step
      (``joint_limit_reached`` is -1 for none, ``is_success`` is in every step's info); ``step()`` after
      termination raises ``ResetNeeded``; kwargs, actions and ``reset`` options are checked strictly.
    * v0: initial release.
    """

    def __init__(
        self,
        free_axes: str | Sequence[str] = "ry",
        bounds: BoundsSpec | None = None,
        shrink_to_goal: bool = True,
        start: ArrayLike = case_study.P1,
        end: ArrayLike = case_study.P2,
        orientation: ArrayLike | None = None,
        speed: float = case_study.SPEED,
        q0: ArrayLike | None = None,
        **kwargs: Any,
    ) -> None:
        if isinstance(kwargs.get("robot", "lwr4plus"), str) and kwargs.get("robot", "lwr4plus") in ROBOT_NAMES:
            kwargs.setdefault("tool_length", case_study.TOOL_LENGTH)
        super().__init__(**kwargs)
        default_quat = quat_from_matrix(case_study.ORIENTATION)
        quat = default_quat if orientation is None else real_array("orientation", orientation, (4,))
        points = [real_array(name, value, (3,)) for name, value in (("start", start), ("end", end))]
        for name, point in zip(("start", "end"), points, strict=True):
            check_in_workspace(name, point, self.reach)
        speed = real_number("speed", speed, low=0.0, high=MAX_SPEED, unit="m/s")
        timing = PathTiming(LinePath(points[0], points[1], quat), speed)
        shrink = boolean("shrink_to_goal", shrink_to_goal)
        region = make_region(free_axes, bounds, timing, shrink, default_caps=DEFAULT_CAPS)
        rotation = matrix_from_quat(timing.path.quaternion(0.0))
        lower, upper = self.kinematics.position_limits()
        seeds = np.vstack(
            [case_study.START_SEED, np.random.default_rng(0).uniform(lower, upper, size=(REACH_SEEDS, 7))]
        )
        if q0 is None:
            # The paper's start on the LWR4+; on another robot the first of the fixed seeds that converges.
            start_q = solve_ik_from_any(self.kinematics, timing.path.position(0.0), rotation, seeds, max_iterations=200)
        else:
            start_q = real_array("q0", q0, (7,))
            if np.any(start_q <= self.lower_limits) or np.any(start_q >= self.upper_limits):
                raise ConfigurationError(
                    f"q0 must lie strictly inside the joint limits +-{np.degrees(self.upper_limits).round(0).tolist()} "
                    f"deg, got {np.degrees(start_q).round(2).tolist()} deg"
                )
            position, _ = self.kinematics.pose_at(start_q)
            if np.linalg.norm(position - timing.path.position(0.0)) > START_TOLERANCE:
                raise ConfigurationError(f"q0 puts the TCP at {position.round(4).tolist()}, not on the path start")
        seeds[0] = start_q
        solve_ik_from_any(self.kinematics, timing.path.position(1.0), rotation, seeds, max_iterations=200)  # goal?
        self._task = Task(timing, region, start_q)

    def _make_task(self) -> Task:
        return self._task
