"""Section 5 of the paper: the line P1 -> P2 with the tool pointing down, and its three cases.

The paper gives neither the tool nor the start configuration. We use a tool 0.12 m beyond the flange
and the inverse-kinematics solution at P1 nearest to ``START_SEED``: with that start, standard
control (eq. 5 with eq. 13) drives q4 into its limit after about 3.2 s, as in Fig. 1, while both
bounded-redundancy cases complete (Figs. 2 and 3). With the tool pointing down at (0.25, 0, 0.4) a
much shorter tool brings the wrist too close to the shoulder for any elbow angle within its limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

from bfr_gym.control.controller import BoundedRedundancyController
from bfr_gym.control.equations import joint_limit_avoidance
from bfr_gym.control.region import AXIS_PRESETS, FreeRegion, GoalShrinkingBounds
from bfr_gym.control.rollout import NullSpacePolicy
from bfr_gym.core.rotations import quat_from_matrix, rotation_about
from bfr_gym.errors import ConfigurationError
from bfr_gym.paths import LinePath, PathTiming
from bfr_gym.robot.catalog import load_robot
from bfr_gym.robot.ik import solve_ik
from bfr_gym.robot.kinematics import Kinematics

FloatArray = NDArray[np.float64]

P1: Final = np.array([0.25, -0.5, 0.4])
P2: Final = np.array([0.25, 0.5, 0.4])
#: Tool pointing down: Q = Q(R_y(pi)).
ORIENTATION: Final = rotation_about("y", np.pi)
SPEED: Final = 0.125  # [m/s]
KP: Final = 100.0  # [1/s]
#: ``a`` of eq. (13).
CRITICAL_FRACTION: Final = 0.9
#: ``K_n`` of eq. (13) [1/s]; the paper does not state it.
NULL_SPACE_GAIN: Final = 10.0
#: Saturation of eq. (11) [m/s, rad/s]; the paper does not state it.
SELF_MOTION_LIMIT: Final = 1.0
TOOL_LENGTH: Final = 0.12  # [m]
#: IK seed for the start configuration [rad] (about (-71, -26, 11, 75, -5, -80, -60) deg).
START_SEED: Final = np.radians([-71.0, -26.0, 11.0, 75.0, -5.0, -80.0, -60.0])
#: Caps of the bounds ``min(2 ||p(s) - p(1)||, cap)`` per case, in the order of the free axes.
BOUND_CAPS: Final[dict[str, tuple[float, ...]]] = {"none": (), "ry": (0.4,), "full": (0.1, 0.05, 0.2, 0.4, 0.6)}
SCENARIOS: Final = tuple(BOUND_CAPS)


def line_timing() -> PathTiming:
    """The paper's line at 0.125 m/s."""
    return PathTiming(LinePath(P1, P2, quat_from_matrix(ORIENTATION)), SPEED)


def region(scenario: str, timing: PathTiming) -> FreeRegion:
    """Free region of ``scenario`` (``"none"``, ``"ry"`` or ``"full"``) in world axes."""
    if scenario not in BOUND_CAPS:
        raise ConfigurationError(f"unknown scenario {scenario!r}; accepted are {SCENARIOS}")
    caps = np.array(BOUND_CAPS[scenario])
    bounds = GoalShrinkingBounds(timing.path, -caps, caps) if caps.size else None
    return FreeRegion(AXIS_PRESETS[scenario], bounds)


def start_configuration(kinematics: Kinematics) -> FloatArray:
    """The start configuration at P1 [rad], shape (7,)."""
    return solve_ik(kinematics, P1, ORIENTATION, START_SEED)


def joint_limit_policy(kinematics: Kinematics) -> NullSpacePolicy:
    """Eq. (13) with the case study's ``a`` and ``K_n``."""
    lower, upper = kinematics.position_limits()
    return lambda q, t: joint_limit_avoidance(q, lower, upper, CRITICAL_FRACTION, NULL_SPACE_GAIN)


@dataclass(frozen=True)
class CaseStudy:
    """Everything needed to run one case: controller, start and null-space policy."""

    scenario: str
    controller: BoundedRedundancyController
    q0: FloatArray
    policy: NullSpacePolicy


def build(scenario: str, tool_length: float = TOOL_LENGTH) -> CaseStudy:
    """Set up ``scenario`` (``"none"``, ``"ry"`` or ``"full"``) of Section 5."""
    kinematics = Kinematics(load_robot("lwr4plus", tool_length))
    timing = line_timing()
    controller = BoundedRedundancyController(
        kinematics, timing, region(scenario, timing), kp=KP, self_motion_limit=SELF_MOTION_LIMIT
    )
    return CaseStudy(scenario, controller, start_configuration(kinematics), joint_limit_policy(kinematics))
