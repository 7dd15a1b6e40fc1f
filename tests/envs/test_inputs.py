"""Strict input checks of the environments: bad kwargs fail at ``gymnasium.make``, bad actions and reset
options at the call, with a message that says what is accepted; nothing is silently changed."""

import pickle

import gymnasium as gym
import numpy as np
import pytest

import bfr_gym
from bfr_gym.envs.reward import RewardWeights
from bfr_gym.errors import BfrGymError

LINE = "bfr_gym/LineTracking-v2"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"kp": -1.0}, r"kp must be > 0 and kp \* dt < 1"),
        ({"kp": 1e6}, r"kp \* dt < 1"),
        ({"kp": "fast"}, "kp must hold real numbers"),
        ({"kp": [100.0, 100.0]}, r"kp must be a scalar or have shape \(6,\)"),
        ({"self_motion_limit": 0.0}, "self_motion_limit must be > 0"),
        ({"self_motion_limit": float("inf")}, "self_motion_limit must be finite"),
        ({"tracking_tolerance": 0.0}, "tracking_tolerance must be > 0"),
        ({"null_space_speed": [1.0, 2.0]}, r"null_space_speed must be > 0 \[rad/s\], a scalar or one per joint \(7,\)"),
        ({"null_space_speed": -1.0}, "null_space_speed must be > 0"),
        ({"reward_weights": {"sucess": 1.0}}, r"reward_weights must be RewardWeights or a mapping of \('success'"),
        ({"reward_weights": {"success": float("nan")}}, "reward_weights.success must be a finite number"),
        ({"reward_weights": 3}, "reward_weights must be RewardWeights"),
        ({"controller_implementation": "numba"}, "controller_implementation must be 'auto' or 'reference'"),
        ({"tool_length": True}, "tool_length must be a real number"),
        ({"tool_length": 0.9}, r"tool_length must be a finite number in \[0, 0.5\] m"),
        ({"action_rate": 0.0}, r"action_rate must be a finite number in \(0, 500\] Hz"),
        ({"shrink_to_goal": "no"}, "shrink_to_goal must be True or False, got 'no'"),
        ({"free_axes": "ry", "bounds": [float("inf")]}, "bounds for axes .* must be finite"),
        ({"free_axes": "ry", "bounds": [1e6]}, r"at most 1.0 m \(x, y, z\) or pi rad"),
        ({"free_axes": "x", "bounds": [1.5]}, r"at most 1.0 m"),
        ({"free_axes": "ry", "bounds": ["wide"]}, "bounds must be numbers"),
        ({"q0": np.full(7, 3.0)}, "q0 must lie strictly inside the joint limits"),
        ({"q0": ["a"] * 7}, "q0 must hold real numbers"),
        ({"start": [0.25, -0.5, -0.3]}, "below the floor clearance"),
        ({"orientation": [1.0, 0.0, 0.0, 1.0]}, "unit quaternion"),
        ({"speed": "fast"}, "speed must be a real number"),
        ({"plant": ["kinematic"]}, "unknown plant"),
    ],
)
def test_bad_kwargs_fail_at_make_with_what_is_accepted(kwargs, message):
    with pytest.raises(BfrGymError, match=message):
        gym.make(LINE, **kwargs)


@pytest.mark.parametrize("env_id", bfr_gym.ENV_IDS)
def test_shared_kwargs_are_checked_on_every_id(env_id):
    with pytest.raises(BfrGymError, match="kp must"):
        gym.make(env_id, kp=0.0)


def test_reward_weights_may_be_given_by_name():
    env = gym.make(LINE, reward_weights={"success": 5.0})
    assert env.unwrapped.reward_weights == RewardWeights(success=5.0)


@pytest.fixture
def env():
    environment = gym.make(LINE)
    environment.reset(seed=0)
    yield environment
    environment.close()


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.full(7, 1j), "real numbers"),
        (["a"] * 7, "real numbers"),
        (np.ones(7, dtype=bool), "real numbers"),
        (np.zeros(6), r"shape \(7,\)"),
        ([0.0, [1.0]], "real array"),
        (np.array([0, np.nan, 0, 0, 0, np.inf, 0]), r"finite; entries \[1, 5\] are \[nan, inf\]"),
    ],
)
def test_non_real_actions_are_refused(env, action, message):
    with pytest.raises(BfrGymError, match=message):
        env.unwrapped.step(action)


def test_huge_finite_actions_are_clipped_like_any_other():
    """1e308 would overflow a sum; it is a finite action and acts as +1."""
    huge, unit = gym.make(LINE), gym.make(LINE)
    huge.reset(seed=0)
    unit.reset(seed=0)
    for sign in (1.0, -1.0):
        a = huge.step(np.full(7, sign * 1e308))[0]
        b = unit.step(np.full(7, sign * 1.0, dtype=np.float32))[0]
        np.testing.assert_array_equal(a, b)


def test_step_after_termination_raises_and_moves_nothing():
    env = gym.make(LINE, free_axes="none")  # the paper's Fig. 1: eq. 5 alone stops at q4's limit
    env.reset(seed=0)
    terminated = False
    while not terminated:
        *_, terminated, truncated, _ = env.step(np.zeros(7, dtype=np.float32))
        assert not truncated
    q = env.unwrapped.data.qpos.copy()
    with pytest.raises(gym.error.ResetNeeded, match="terminated"):
        env.unwrapped.step(np.zeros(7, dtype=np.float32))
    np.testing.assert_array_equal(env.unwrapped.data.qpos, q)
    env.reset(seed=0)
    env.step(np.zeros(7, dtype=np.float32))  # a reset starts a new episode


def test_step_before_reset_raises():
    with pytest.raises(gym.error.ResetNeeded):
        gym.make(LINE).unwrapped.step(np.zeros(7, dtype=np.float32))


@pytest.mark.parametrize("options", [{"task": 1}, {"seed": 3}, "fast"])
def test_unknown_reset_options_are_refused(options):
    with pytest.raises(BfrGymError, match="reset\\(\\) takes no options"):
        gym.make(LINE).reset(seed=0, options=options)


def test_empty_reset_options_are_accepted():
    gym.make(LINE).reset(seed=0, options={})


@pytest.mark.parametrize("plant", ["kinematic", "dynamic"])
@pytest.mark.parametrize("env_id", bfr_gym.ENV_IDS)
def test_envs_pickle_with_the_standard_library_and_continue_identically(env_id, plant):
    """Also the dynamic plant, whose compiled period acts on views of its own MuJoCo data (rebound in the copy)."""
    env = gym.make(env_id, plant=plant)
    env.reset(seed=3)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(6, 7)).astype(np.float32)
    env.step(actions[0])
    copy = pickle.loads(pickle.dumps(env))
    for action in actions[1:]:
        a, b = env.step(action), copy.step(action)
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1] == b[1]
        # The copy's MuJoCo data moves with it (its contact check and pictures read it), not only its observation.
        np.testing.assert_array_equal(env.unwrapped.data.qpos, copy.unwrapped.data.qpos)
        np.testing.assert_array_equal(env.unwrapped._trace[-1], copy.unwrapped._trace[-1])
