"""LineTracking-v2 configuration: what is accepted and what is refused."""

import gymnasium as gym
import numpy as np
import pytest

from bfr_gym.envs.line_tracking import LineTrackingEnv
from bfr_gym.errors import BfrGymError


def test_presets_and_explicit_axes():
    assert LineTrackingEnv(free_axes="full").task_axes() == ("x", "z", "rx", "ry", "rz")
    env = LineTrackingEnv(free_axes=["rz", "x"], bounds=[0.05, 0.3])
    assert env.task_axes() == ("x", "rz")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"free_axes": "pitch"}, r"unknown free axes 'pitch'.*\('none', 'ry', 'full'\)"),
        ({"free_axes": ["x", "roll"]}, r"unknown axis names \['roll'\].*'rx'"),
        ({"free_axes": "ry", "bounds": [-0.1]}, "must be >= 0"),
        ({"free_axes": "ry", "bounds": [[0.1], [0.2]]}, r"lower <= 0 <= upper"),
        ({"free_axes": "ry", "bounds": [0.1, 0.2]}, r"shape \(1,\)"),
        ({"free_axes": "ry", "bounds": [float("nan")]}, "finite"),
        ({"start": [3.0, 0.0, 0.4]}, "start .* beyond the arm's reach"),
        ({"end": [0.25, 2.5, 0.4]}, "end .* beyond the arm's reach"),
        ({"start": [0.25, -0.5, -0.3]}, r"below the floor clearance: z must be >= 0.02 m"),
        ({"start": [0.7, 0.0, 0.9], "end": [0.7, 0.3, 0.9]}, "unreachable|no inverse-kinematics"),
        ({"q0": np.zeros(7)}, "not on the path start"),
        ({"q0": np.zeros(5)}, r"shape \(7,\)"),
        ({"tool_length": -0.1}, "tool_length"),
        ({"plant": "soft"}, r"unknown plant 'soft'.*'kinematic', 'dynamic'"),
        ({"control_rate": 100.0}, r"control_rate must be a finite number in \[500, 100000\] Hz"),
        ({"action_rate": 33.0}, "whole number"),
        ({"speed": 0.0}, r"speed must be a finite number in \(0, 1\] m/s"),
    ],
)
def test_bad_configuration_raises_at_construction(kwargs, message):
    with pytest.raises(BfrGymError, match=message):
        gym.make("bfr_gym/LineTracking-v2", **kwargs)


def test_task_does_not_depend_on_seed():
    env = gym.make("bfr_gym/LineTracking-v2")
    first, _ = env.reset(seed=1)
    second, _ = env.reset(seed=2)
    np.testing.assert_array_equal(first, second)


def test_dynamic_plant_tracks_the_line_and_reports_constraints():
    env = gym.make("bfr_gym/LineTracking-v2", free_axes="ry", plant="dynamic")
    env.reset(seed=0)
    worst_tracking = 0.0
    for _ in range(50):
        _, _, terminated, truncated, info = env.step(np.zeros(7, dtype=np.float32))
        worst_tracking = max(worst_tracking, float(np.abs(info["deviation"][:3]).max()))
        assert not terminated and not truncated
    assert worst_tracking < 2e-3  # servo tracking error of the TCP [m]
    assert info["progress"] == pytest.approx(50 * 0.04 / 8.0)


def test_unknown_render_mode_is_refused():
    with pytest.raises(BfrGymError, match=r"unknown render_mode 'ansi'.*'rgb_array'\]"):
        LineTrackingEnv(render_mode="ansi")


@pytest.mark.parametrize("implementation", ["auto", "reference"])
def test_a_path_too_fast_for_the_joints_stops_at_the_bound_instead_of_leaving_it(implementation):
    """At 0.5 m/s the shrinking bounds of the 'full' case outrun the joints near the goal: the motion stops
    (a failure, ``bound_stop``) before any step would leave a bound by more than the tolerance."""
    from agents.policies.baselines import JointLimitAvoidancePolicy

    env = gym.make("bfr_gym/LineTracking-v2", free_axes="full", speed=0.5, controller_implementation=implementation)
    obs, _ = env.reset(seed=0)
    policy = JointLimitAvoidancePolicy.for_env(env)
    limited = False
    for _ in range(250):
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        assert info["cost"] == 0.0
        limited |= info["task_velocity_limited"]
        if terminated or truncated:
            break
    assert terminated and info["bound_stop"] and limited
    assert info["is_success"] is False and info["joint_limit_reached"] == -1
    assert info["reward_completion"] < 0.0
