"""The compiled step's inputs: built for the tasks it runs, refused (not silently replaced) for others."""

import numpy as np
import pytest

from bfr_gym.control import BoundedRedundancyController, ConstantBounds, FreeRegion
from bfr_gym.errors import ConfigurationError
from bfr_gym.paths import LinePath, PathTiming
from bfr_gym.robot import Kinematics


def test_unsupported_tasks_are_refused():
    kinematics = Kinematics()
    path = LinePath([0.5, 0.0, 0.5], [0.5, 0.3, 0.5], [0.0, 1.0, 0.0, 0.0])
    timing = PathTiming(path, 0.1)
    rotating = FreeRegion("ry", ConstantBounds(np.array([-0.1]), np.array([0.1])), frame=lambda s: np.eye(3))
    with pytest.raises(ConfigurationError, match="constant task frames"):
        BoundedRedundancyController(kinematics, timing, rotating)

    def schedule(s, t):
        return np.array([-0.1]), np.array([0.1])

    with pytest.raises(ConfigurationError, match="ConstantBounds and GoalShrinkingBounds"):
        BoundedRedundancyController(kinematics, timing, FreeRegion("ry", schedule))
