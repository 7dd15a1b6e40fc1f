"""Every registered environment: API conformance, determinism, vectorisation, the safety guarantee."""

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch._dynamo  # noqa: F401  (before the first mujoco.Renderer: docs/facts.md, "Libraries")
from gymnasium.utils.env_checker import check_env as gym_check_env
from hypothesis import given, settings
from hypothesis import strategies as st
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.vec_env import SubprocVecEnv

import bfr_gym
from bfr_gym.envs.base import BOUND_TOLERANCE
from bfr_gym.robot import ROBOT_NAMES

INFO_KEYS = {
    "deviation": (6,),
    "bound_lower": (6,),
    "bound_upper": (6,),
    "tracking_error": (2,),
    "ee_pos": (3,),
    "ee_quat": (4,),
    "target_pos": (3,),
    "target_quat": (4,),
}


def test_env_ids_are_read_from_the_registry():
    assert bfr_gym.ENV_IDS == (
        "bfr_gym/LineTracking-v2",
        "bfr_gym/RandomLine-v3",
        "bfr_gym/RandomPath-v2",
        "bfr_gym/ObstacleLine-v3",
    )
    assert bfr_gym.ENV_IDS == bfr_gym.NATIVE_VECTOR_IDS
    assert set(bfr_gym.ENV_IDS) == {env_id for env_id in gym.registry if env_id.startswith("bfr_gym/")}


@pytest.mark.parametrize("robot", ROBOT_NAMES)
@pytest.mark.parametrize("env_id", bfr_gym.ENV_IDS)
def test_gymnasium_checker_passes_without_warnings(env_id, robot):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, robot=robot, render_mode="rgb_array", render_size=(96, 128))
        gym_check_env(env.unwrapped)
        env.close()


@pytest.mark.parametrize("robot", ROBOT_NAMES)
@pytest.mark.parametrize("env_id", bfr_gym.ENV_IDS)
def test_sb3_checker_passes_without_warnings(env_id, robot):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, robot=robot)
        sb3_check_env(env.unwrapped, warn=True)
        env.close()


def rollout(env_id, seed, actions, **kwargs):
    env = gym.make(env_id, **kwargs)
    obs, info = env.reset(seed=seed)
    record = [(obs, 0.0, info)]
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        record.append((obs, float(reward), info))
        if terminated or truncated:
            break
    env.close()
    return record


def assert_same(first, second):
    assert len(first) == len(second)
    for (obs_a, rew_a, info_a), (obs_b, rew_b, info_b) in zip(first, second, strict=True):
        np.testing.assert_array_equal(obs_a, obs_b)
        assert rew_a == rew_b
        assert info_a.keys() == info_b.keys()
        for key in info_a:
            np.testing.assert_array_equal(info_a[key], info_b[key], err_msg=key)


@pytest.mark.parametrize("env_id", bfr_gym.ENV_IDS)
def test_same_seed_same_rollout(env_id):
    actions = np.random.default_rng(0).uniform(-1, 1, size=(15, 7)).astype(np.float32)
    assert_same(rollout(env_id, 3, actions), rollout(env_id, 3, actions))


def test_different_seeds_give_different_random_tasks():
    env = gym.make("bfr_gym/RandomLine-v3").unwrapped
    starts = []
    for seed in range(5):
        env.reset(seed=seed)
        starts.append(env.task.timing.path.position(0.0))
    assert len(np.unique(np.round(starts, 6), axis=0)) == 5


@pytest.mark.parametrize("env_id", bfr_gym.ENV_IDS)
def test_info_has_every_documented_key(env_id):
    env = gym.make(env_id)
    _, info = env.reset(seed=0)
    _, reward, _terminated, _truncated, info = env.step(env.action_space.sample())
    assert isinstance(reward, float)
    for key, shape in INFO_KEYS.items():
        assert np.shape(info[key]) == shape, key
    for key in ("bound_usage", "joint_margin", "cost", "progress"):
        assert isinstance(info[key], float), key
    assert isinstance(info["collision"], bool)
    assert 0.0 <= info["joint_margin"] <= 1.0
    np.testing.assert_allclose(info["ee_pos"], env.unwrapped.data.site("tcp").xpos)
    assert {k for k in info if k.startswith("reward_")} == {
        "reward_completion",
        "reward_margin",
        "reward_deviation",
        "reward_action",
    }
    assert reward == pytest.approx(sum(v for k, v in info.items() if k.startswith("reward_")))


@pytest.mark.parametrize("env_id", bfr_gym.ENV_IDS)
@pytest.mark.parametrize("vectorization_mode", ["sync", "async"])
def test_make_vec_runs_through_many_episodes(env_id, vectorization_mode):
    """4 envs until 20 episodes have ended (at most 2,000 steps), at different times, with different outcomes (the
    info of an ended episode once had None where the others had ints, which broke Gymnasium's stacking). Stopping
    there keeps the obstacle id, whose random-action episodes are short and whose resets are slow, cheap."""
    envs = gym.make_vec(env_id, num_envs=4, vectorization_mode=vectorization_mode)
    obs, _ = envs.reset(seed=1)
    envs.action_space.seed(1)
    assert obs.shape[0] == 4 and obs.shape[1:] == gym.make(env_id).observation_space.shape
    episodes = steps = 0
    while episodes < 20 and steps < 2000:
        obs, rewards, terminated, truncated, info = envs.step(envs.action_space.sample())
        episodes += int((terminated | truncated).sum())
        steps += 1
    assert rewards.shape == (4,) and info["joint_limit_reached"].dtype.kind == "i"
    assert info["tracking_error"].shape == (4, 2)
    assert episodes >= 20
    envs.close()  # returns (async workers are shut down)


def _signature(info):
    return {key: (type(value).__name__, np.shape(value), getattr(value, "dtype", None)) for key, value in info.items()}


@pytest.mark.parametrize("env_id", bfr_gym.ENV_IDS)
def test_info_keys_types_and_shapes_are_the_same_in_every_step(env_id):
    """Reset, running steps and the last step (here a failure at a joint limit or a success) alike."""
    env = gym.make(env_id)
    env.action_space.seed(0)
    _, info = env.reset(seed=0)
    expected = _signature(info)
    for _ in range(3):
        env.reset()
        done = False
        while not done:
            *_, terminated, truncated, info = env.step(env.action_space.sample())
            assert _signature(info) == expected
            done = terminated or truncated


def make_random_line():
    import bfr_gym  # noqa: F401  (workers start fresh: registering happens on import)

    return gym.make("bfr_gym/RandomLine-v3")


def test_sb3_subproc_vec_env_runs():
    envs = SubprocVecEnv([make_random_line for _ in range(2)])
    obs = envs.reset()
    obs, _rewards, _dones, infos = envs.step(np.zeros((2, 7), dtype=np.float32))
    assert obs.shape == (2, 62) and len(infos) == 2
    envs.close()


@pytest.mark.parametrize("env_id", bfr_gym.ENV_IDS)
def test_rgb_array_rendering(env_id):
    env = gym.make(env_id, render_mode="rgb_array", render_size=(120, 160))
    env.reset(seed=0)
    first = np.asarray(env.render())
    for _ in range(5):
        env.step(np.ones(7, dtype=np.float32))
    image = np.asarray(env.render())
    assert image.shape == (120, 160, 3) and image.dtype == np.uint8
    assert image.std() > 5  # a scene, not a blank frame
    assert not np.array_equal(first, image)  # the robot moved
    env.close()


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.zeros(6), r"shape \(7,\)"),
        (np.array([0, np.nan, 0, 0, 0, np.inf, 0]), r"entries \[1, 5\]"),
    ],
)
def test_bad_action_raises(action, message):
    env = gym.make("bfr_gym/LineTracking-v2")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_out_of_range_action_is_clipped_not_refused():
    first = rollout("bfr_gym/LineTracking-v2", 0, [np.full(7, 5.0, np.float32)])
    second = rollout("bfr_gym/LineTracking-v2", 0, [np.ones(7, np.float32)])
    np.testing.assert_array_equal(first[-1][0], second[-1][0])


ACTION_PATTERNS = st.sampled_from(["random", "bang-bang", "max", "min", "alternating"])


@settings(max_examples=15, deadline=None, derandomize=True, database=None)  # the same examples in every CI run
@given(seed=st.integers(0, 10_000), pattern=ACTION_PATTERNS)
def test_no_action_sequence_leaves_the_bounds(seed, pattern):
    env = gym.make("bfr_gym/RandomLine-v3")
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    for step in range(100):
        if pattern == "random":
            action = rng.uniform(-1, 1, 7)
        elif pattern == "bang-bang":
            action = rng.choice([-1.0, 1.0], 7)
        elif pattern == "alternating":
            action = np.full(7, 1.0 if step % 2 else -1.0)
        else:
            action = np.full(7, 1.0 if pattern == "max" else -1.0)
        _, _, terminated, truncated, info = env.step(action.astype(np.float32))
        free = env.unwrapped.task.region.mask
        deviation, lower, upper = info["deviation"], info["bound_lower"], info["bound_upper"]
        assert np.all(deviation[free] <= upper[free] + BOUND_TOLERANCE)
        assert np.all(deviation[free] >= lower[free] - BOUND_TOLERANCE)
        tolerance = env.unwrapped.tracking_tolerance
        assert np.all(np.abs(deviation[~free]) <= tolerance[~free] + BOUND_TOLERANCE)
        assert info["cost"] == 0.0
        if terminated or truncated:
            break
    env.close()


def test_two_free_rotations_deviate_by_tenths_while_the_third_is_held():
    """Composing rotations about rx and rz drags eq. 7's ry component along (by about rx * rz / 2); the exact
    check holds ry within its tracking tolerance while both free axes go to their 0.5 rad bounds."""
    env = gym.make("bfr_gym/LineTracking-v2", free_axes=["rx", "rz"], bounds=[0.5, 0.5], shrink_to_goal=False)
    env.reset(seed=0)
    action = np.array([-1, 1, -1, 1, -1, 1, -1], dtype=np.float32)
    smallest_free, worst_held = 0.0, 0.0
    for _ in range(40):
        *_, terminated, _, info = env.step(action)
        rx, ry, rz = info["deviation"][3:]
        smallest_free, worst_held = max(smallest_free, min(abs(rx), abs(rz))), max(worst_held, abs(ry))
        assert info["cost"] == 0.0 and not terminated
    assert smallest_free > 0.45  # both free rotations far out at once
    assert worst_held <= 1e-3 + BOUND_TOLERANCE


def test_every_id_and_the_vector_env_step_through_one_compiled_overload():
    """Each other numba type of the loop's inputs (an F-ordered path sample, prange's unsigned index) compiled
    the control loop once more, 25 to 40 s on first use; in a fresh process, so other tests' calls don't count.
    The single env calls the loop through ``advance_measured``, the vector env through ``_advance_one``."""
    code = """
import gymnasium as gym, numpy as np, bfr_gym
from bfr_gym.control import step
from bfr_gym.envs import agent_step, batch_kernel
for env_id in bfr_gym.ENV_IDS:
    env = gym.make(env_id); env.reset(seed=0); env.step(np.zeros(7, np.float32))
for env_id in bfr_gym.NATIVE_VECTOR_IDS:
    envs = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point"); envs.reset(seed=0)
    envs.step(np.zeros((3, 7), np.float32))
print(len(agent_step.advance_measured.signatures), len(step.step.signatures), len(batch_kernel._advance_one.signatures))
"""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    kinematic, step_, per_env = (int(n) for n in result.stdout.split())
    assert kinematic == 1 and step_ <= 1 and per_env <= 1, result.stdout
