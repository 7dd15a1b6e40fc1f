"""The bounded-functional-redundancy controller (eqs. 5-13) and its free-motion region."""

from bfr_gym.control.controller import BoundedRedundancyController, ControlStep
from bfr_gym.control.region import (
    AXIS_NAMES,
    AXIS_PRESETS,
    BoundSchedule,
    ConstantBounds,
    FreeRegion,
    GoalShrinkingBounds,
    parse_axes,
)
from bfr_gym.control.rollout import Rollout, run_kinematic

__all__ = [
    "AXIS_NAMES",
    "AXIS_PRESETS",
    "BoundSchedule",
    "BoundedRedundancyController",
    "ConstantBounds",
    "ControlStep",
    "FreeRegion",
    "GoalShrinkingBounds",
    "Rollout",
    "parse_axes",
    "run_kinematic",
]
