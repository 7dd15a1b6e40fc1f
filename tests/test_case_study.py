"""Section 5 of the paper: the three cases and their outcomes (Figs. 1-3)."""

from functools import cache

import numpy as np
import pytest

from bfr_gym import case_study
from bfr_gym.control import Rollout, run_kinematic
from bfr_gym.errors import ConfigurationError
from bfr_gym.robot import Kinematics
from bfr_gym.robot.catalog import load_robot


@cache
def outcome(scenario: str) -> Rollout:
    study = case_study.build(scenario)
    return run_kinematic(study.controller, study.q0, study.policy)


def test_the_start_is_at_p1_with_the_tool_pointing_down():
    kin = Kinematics(load_robot("lwr4plus", case_study.TOOL_LENGTH))
    q0 = case_study.start_configuration(kin)
    kin.update(q0)
    np.testing.assert_allclose(kin.position(), case_study.P1, atol=1e-9)
    np.testing.assert_allclose(kin.rotation(), case_study.ORIENTATION, atol=1e-9)
    np.testing.assert_allclose(kin.rotation()[:, 2], [0.0, 0.0, -1.0], atol=1e-9)  # tool axis down
    lower, upper = kin.position_limits()
    assert np.all(q0 > lower) and np.all(q0 < upper)
    assert np.abs(q0 - case_study.START_SEED).max() < np.radians(2.0)  # the seed's branch


def test_standard_control_stops_at_the_joint_4_limit_after_about_3_seconds():
    """Fig. 1: eq. (5) with eq. (13) tracks the path until q4 reaches its limit."""
    rollout = outcome("none")
    assert rollout.aborted_joint == 4
    assert rollout.abort_time is not None and 2.5 < rollout.abort_time < 4.0
    assert not rollout.completed
    assert abs(rollout.q[-1, 3]) == pytest.approx(np.radians(120.0), abs=1e-12)
    assert np.abs(rollout.deviation).max() < 1e-3  # it was tracking the path when it stopped


@pytest.mark.parametrize("scenario", ["ry", "full"])
def test_bounded_redundancy_completes_within_the_bounds(scenario):
    """Figs. 2 and 3: the self-motion in the free region avoids the limit, and the goal is reached."""
    rollout = outcome(scenario)
    assert rollout.completed
    assert rollout.aborted_joint is None
    assert rollout.max_violation <= 1e-5
    assert rollout.final_position_error <= 1e-3
    assert rollout.final_orientation_error <= 1e-3
    lower, upper = Kinematics().position_limits()
    assert np.all(rollout.q > lower) and np.all(rollout.q < upper)


def test_the_free_region_is_used_and_its_caps_are_kept():
    """Case "full": deviations stay within min(2 ||p(s) - p(1)||, caps), and the robot really uses the freedom."""
    rollout = outcome("full")
    caps = np.array(case_study.BOUND_CAPS["full"])
    free = np.array([0, 2, 3, 4, 5])  # x, z, r_x, r_y, r_z
    largest = np.abs(rollout.deviation[:, free]).max(axis=0)
    assert np.all(largest <= caps + 1e-5), largest
    assert largest.max() > 0.05  # not a trivial pass: the self-motion left the path
    np.testing.assert_array_equal(rollout.bound_upper[0, free], caps)  # far from the goal: the caps
    assert np.abs(rollout.deviation[:, 1]).max() < 1e-3  # y, towards the goal, is tracked


def test_case_ry_deviates_only_about_y():
    rollout = outcome("ry")
    assert np.abs(rollout.deviation[:, 4]).max() > 0.05
    assert np.abs(np.delete(rollout.deviation, 4, axis=1)).max() < 1e-3


def test_unknown_scenario_lists_the_accepted_ones():
    with pytest.raises(ConfigurationError, match=r"'fig4'.*\('none', 'ry', 'full'\)"):
        case_study.build("fig4")
