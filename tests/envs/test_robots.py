"""The ``robot`` kwarg: every id on every shipped robot and on a user's file, and the errors for bad ones."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import bfr_gym
from agents.evaluation.rollouts import run_episode
from agents.policies.baselines import JointLimitAvoidancePolicy, ZeroPolicy
from bfr_gym.errors import ConfigurationError
from bfr_gym.robot import ROBOT_NAMES
from bfr_gym.robot.catalog import asset_path, robot_mjcf


@pytest.mark.parametrize("robot", ROBOT_NAMES)
@pytest.mark.parametrize("env_id", bfr_gym.ENV_IDS)
def test_both_baselines_run_on_every_robot_within_its_limits(env_id, robot):
    env = gym.make(env_id, robot=robot)
    base = env.unwrapped
    for policy in (ZeroPolicy(), JointLimitAvoidancePolicy.for_env(env)):
        episode = run_episode(env, policy, seed=3)
        assert episode.steps > 0 and episode.violations == 0
        q = np.array(base.data.qpos)
        assert np.all(q >= base.lower_limits - 1e-9) and np.all(q <= base.upper_limits + 1e-9)


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_the_robot_is_the_one_asked_for(robot):
    base = gym.make("bfr_gym/RandomLine-v3", robot=robot).unwrapped
    assert base.arm.mjcf == robot_mjcf(robot)
    assert base.model.nq == 7 and base.kinematics.model.nq == 7
    np.testing.assert_array_equal(base.lower_limits, base.arm.lower)
    np.testing.assert_array_equal(base.velocity_limits, base.arm.velocity_limits)


def test_observations_of_asymmetric_limits_stay_in_the_box():
    env = gym.make("bfr_gym/RandomLine-v3", robot="panda")  # elbow -176 .. -4 deg
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(60):
        assert env.observation_space.contains(obs)
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()


def test_a_robot_file_is_accepted(tmp_path: Path):
    path = tmp_path / "my_arm.xml"
    path.write_text(asset_path("iiwa14").read_text())
    env = gym.make("bfr_gym/RandomPath-v2", robot=str(path))
    env.reset(seed=1)
    assert env.unwrapped.arm.name == gym.make("bfr_gym/RandomPath-v2", robot="iiwa14").unwrapped.arm.name


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"robot": "ur5"}, "unknown robot 'ur5'"),
        ({"robot": 7}, "unknown robot 7"),
        ({"robot": "missing.xml"}, "cannot read the robot file"),
        ({"robot": str(asset_path("panda")), "tool_length": 0.1}, "tool_length applies to the shipped robots"),
    ],
)
def test_bad_robots_are_refused_at_make(kwargs, message):
    with pytest.raises(ConfigurationError, match=message):
        gym.make("bfr_gym/RandomLine-v3", **kwargs)


def test_a_six_joint_robot_is_refused(tmp_path: Path):
    text = robot_mjcf("lwr4plus")
    # Weld the last joint: remove its hinge, its servo and its velocity limit.
    hinge = text[text.index('<joint name="a7"') : text.index(">", text.index('<joint name="a7"')) + 1]
    servo = text[
        text.index('<position name="servo_a7"') : text.index("/>", text.index('<position name="servo_a7"')) + 2
    ]
    numeric_start = text.index('<numeric name="velocity_limits"')
    numeric = text[numeric_start : text.index("/>", numeric_start) + 2]
    speeds = numeric.split('data="')[1].split('"')[0].split()[:6]
    text = text.replace(hinge, "").replace(servo, "")
    text = text.replace(numeric, f'<numeric name="velocity_limits" size="6" data="{" ".join(speeds)}"/>')
    path = tmp_path / "six.xml"
    path.write_text(text)
    with pytest.raises(ConfigurationError, match="6 joints"):
        gym.make("bfr_gym/RandomLine-v3", robot=str(path))
