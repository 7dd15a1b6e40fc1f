"""The native vector env (bfr_gym.envs.vector): the same as N single envs, Gymnasium's vector conventions."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.vector import AutoresetMode

import bfr_gym
from bfr_gym.envs.vector import NativeVectorEnv
from bfr_gym.errors import ConfigurationError, InputError
from bfr_gym.robot.catalog import load_robot

#: Agreement required between a sub-env and the single env.
TOLERANCE = 1e-12
#: A short time limit, so that episodes end (and restart) within a few steps.
SHORT = 6


def native(env_id, num_envs, **kwargs):
    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)


def assert_same_step(expected, actual, where):
    """Two vector steps (or resets) alike: arrays to TOLERANCE, the same info keys, dtypes and masks."""
    for name, a, b in zip(("obs", "reward", "terminated", "truncated"), expected[:-1], actual[:-1], strict=True):
        assert a.shape == b.shape and a.dtype == b.dtype, f"{where}: {name}"
        np.testing.assert_allclose(b, a, atol=TOLERANCE, rtol=0, err_msg=f"{where}: {name}")
    expected_info, info = expected[-1], actual[-1]
    assert set(info) == set(expected_info), f"{where}: {set(info) ^ set(expected_info)}"
    for key, value in expected_info.items():
        assert info[key].dtype == value.dtype and info[key].shape == value.shape, f"{where}: info[{key!r}]"
        np.testing.assert_allclose(info[key], value, atol=TOLERANCE, rtol=0, err_msg=f"{where}: info[{key!r}]")


@pytest.mark.parametrize("env_id", bfr_gym.NATIVE_VECTOR_IDS)
def test_native_vector_env_equals_single_envs(env_id):
    """Against SyncVectorEnv over gymnasium.make(id) envs (sub-env k seeded s + k, NEXT_STEP autoreset): every
    observation, reward, flag and info entry, through episodes that end by the time limit or terminate."""
    n, steps = 3, 3 * SHORT + 2
    reference = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", max_episode_steps=SHORT)
    envs = native(env_id, n, max_episode_steps=SHORT)
    assert isinstance(envs, NativeVectorEnv)
    assert envs.metadata["autoreset_mode"] == reference.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    rng = np.random.default_rng(3)
    (expected_obs, expected_info), (obs, info) = reference.reset(seed=7), envs.reset(seed=7)
    none = np.zeros(1)
    assert_same_step((expected_obs, none, none, none, expected_info), (obs, none, none, none, info), "reset")
    ended = 0
    for t in range(steps):
        actions = rng.uniform(-1.5, 1.5, size=(n, 7)).astype(np.float32)  # beyond [-1, 1]: clipped alike
        expected, actual = reference.step(actions), envs.step(actions)
        assert_same_step(expected, actual, f"step {t}")
        ended += int((expected[2] | expected[3]).sum())
    assert ended >= n  # the autoreset was exercised
    reference.close()
    envs.close()


@pytest.mark.parametrize(
    ("env_id", "kwargs", "threads"),
    [
        ("bfr_gym/RandomLine-v3", {}, None),
        ("bfr_gym/ObstacleLine-v3", {}, 1),
        (
            "bfr_gym/LineTracking-v2",
            {"feedback": "measured", "mass_scale": (0.8, 1.2), "servo_gain_scale": (0.9, 1.1)},
            None,
        ),
    ],
)
def test_native_vector_env_on_the_dynamic_plant_equals_single_envs(env_id, kwargs, threads):
    """The dynamic plant's sub-envs step by their own plants, on one or more threads: the same as SyncVectorEnv
    through autoresets, the per-episode model uncertainty drawn alike, and the sub-envs' MuJoCo data live."""
    n, steps = 3, 2 * SHORT + 2
    kwargs = {"plant": "dynamic", "max_episode_steps": SHORT, **kwargs}
    reference = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", **kwargs)
    envs = native(env_id, n, threads=threads, **kwargs)
    rng = np.random.default_rng(9)
    none = np.zeros(1)
    (expected_obs, expected_info), (obs, info) = reference.reset(seed=21), envs.reset(seed=21)
    assert_same_step((expected_obs, none, none, none, expected_info), (obs, none, none, none, info), "reset")
    for t in range(steps):
        actions = rng.uniform(-1.0, 1.0, size=(n, 7)).astype(np.float32)
        assert_same_step(reference.step(actions), envs.step(actions), f"step {t}")
        for single, sub in zip(reference.envs, envs.unwrapped.envs, strict=True):  # type: ignore[attr-defined]
            np.testing.assert_array_equal(sub.data.qpos, single.unwrapped.data.qpos)
            np.testing.assert_array_equal(sub.data.qvel, single.unwrapped.data.qvel)
    reference.close()
    envs.close()


@pytest.mark.parametrize("env_id", ["bfr_gym/LineTracking-v2", "bfr_gym/RandomLine-v3"])
def test_native_vector_env_equals_single_envs_across_task_windows(env_id):
    """Episodes long enough for the controllers to re-sample their task windows (one a second, 25 agent steps),
    which the vector env asks only of the sub-envs whose window ran out."""
    n, steps = 2, 70
    reference = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", max_episode_steps=60)
    envs = native(env_id, n, max_episode_steps=60)
    rng = np.random.default_rng(5)
    reference.reset(seed=11), envs.reset(seed=11)
    for t in range(steps):
        actions = rng.uniform(-0.3, 0.3, size=(n, 7)).astype(np.float32)
        assert_same_step(reference.step(actions), envs.step(actions), f"step {t}")
    reference.close()
    envs.close()


def test_tasks_are_the_sub_envs_own_and_change_at_their_resets():
    envs = native("bfr_gym/RandomLine-v3", 2, autoreset_mode="Disabled")
    assert envs.unwrapped.tasks == [None, None]  # type: ignore[attr-defined]
    envs.reset(seed=0)
    first = envs.unwrapped.tasks  # type: ignore[attr-defined]
    assert first == [env.task for env in envs.unwrapped.envs]  # type: ignore[attr-defined]
    envs.reset(seed=10, options={"reset_mask": np.array([False, True])})
    second = envs.unwrapped.tasks  # type: ignore[attr-defined]
    assert second[0] is first[0] and second[1] is not first[1]
    envs.close()


def test_sub_env_is_the_single_env_after_the_vector_steps():
    """A sub-env's own state follows the vector env's steps: the single env's step from there is the same."""
    envs = native("bfr_gym/LineTracking-v2", 2)
    envs.reset(seed=0)
    for _ in range(3):
        envs.step(np.full((2, 7), 0.3, dtype=np.float32))
    sub = envs.unwrapped.envs[1]  # type: ignore[attr-defined]
    single = gym.make("bfr_gym/LineTracking-v2").unwrapped
    single.reset(seed=1)
    for _ in range(3):
        single.step(np.full(7, 0.3, dtype=np.float32))
    np.testing.assert_allclose(sub.data.qpos, single.data.qpos, atol=TOLERANCE, rtol=0)
    np.testing.assert_allclose(sub.data.site_xpos, single.data.site_xpos, atol=TOLERANCE, rtol=0)
    assert sub._control_step == single._control_step and sub.data.time == single.data.time
    obs = envs.step(np.full((2, 7), -0.2, dtype=np.float32))[0]
    np.testing.assert_allclose(obs[1], single.step(np.full(7, -0.2, dtype=np.float32))[0], atol=TOLERANCE)
    envs.close()


def test_a_robot_file_without_a_shared_world_is_checked_per_sub_env(tmp_path):
    """A wall plane (which copies of the arm could not share, bfr_gym.envs.contacts) makes the vector env check
    each sub-env's contacts in its own MuJoCo data: the same steps as the single envs."""
    wall = '<geom name="wall" type="plane" pos="3 0 0" zaxis="-1 0 0" size="1 1 0.1"/>'
    path = tmp_path / "walled.xml"
    path.write_text(load_robot().mjcf.replace("<worldbody>", f"<worldbody>{wall}", 1))
    kwargs = {"robot": path, "max_episode_steps": SHORT}
    reference = gym.make_vec("bfr_gym/LineTracking-v2", num_envs=2, vectorization_mode="sync", **kwargs)
    envs = native("bfr_gym/LineTracking-v2", 2, **kwargs)
    assert envs.unwrapped._contacts is None  # type: ignore[attr-defined]
    reference.reset(seed=2), envs.reset(seed=2)
    rng = np.random.default_rng(0)
    for t in range(SHORT + 2):
        actions = rng.uniform(-1.0, 1.0, size=(2, 7)).astype(np.float32)
        assert_same_step(reference.step(actions), envs.step(actions), f"step {t}")
    reference.close()
    envs.close()


def test_next_step_autoreset_returns_the_reset_with_zero_reward():
    envs = native("bfr_gym/LineTracking-v2", 2, max_episode_steps=2)
    single = gym.make("bfr_gym/LineTracking-v2", max_episode_steps=2)
    envs.reset(seed=4)
    single.reset(seed=4)
    zeros = np.zeros((2, 7), dtype=np.float32)
    for _ in range(2):
        _, _, terminated, truncated, _ = envs.step(zeros)
    assert truncated.all() and not terminated.any()
    obs, reward, terminated, truncated, info = envs.step(zeros)
    np.testing.assert_array_equal(reward, 0.0)
    assert not terminated.any() and not truncated.any()
    np.testing.assert_array_equal(obs[0], single.reset()[0])  # the unseeded reset that follows seed 4's episode
    np.testing.assert_array_equal(info["time"], 0.0)
    assert info["_time"].all()
    _, _, _, truncated, info = envs.step(zeros)  # a new episode: its first step
    assert not truncated.any() and np.all(info["time"] > 0.0)
    envs.close()


def test_disabled_autoreset_needs_a_masked_reset():
    envs = native("bfr_gym/LineTracking-v2", 2, max_episode_steps=1, autoreset_mode="Disabled")
    assert envs.metadata["autoreset_mode"] == AutoresetMode.DISABLED
    first, _ = envs.reset(seed=0)
    zeros = np.zeros((2, 7), dtype=np.float32)
    stepped = envs.step(zeros)
    assert stepped[3].all()
    with pytest.raises(gym.error.ResetNeeded, match=r"sub-envs \[0, 1\] have ended"):
        envs.step(zeros)
    obs, info = envs.reset(options={"reset_mask": np.array([True, False])})
    assert info["_time"].tolist() == [True, False]
    np.testing.assert_array_equal(obs[0], first[0])  # LineTracking starts every episode alike
    np.testing.assert_array_equal(obs[1], stepped[0][1])  # sub-env 1 is where its episode ended
    with pytest.raises(gym.error.ResetNeeded):
        envs.step(zeros)  # sub-env 1 still needs its reset
    envs.reset(options={"reset_mask": np.array([False, True])})
    assert envs.step(zeros)[0].shape == (2, 62)
    envs.close()


def test_bad_actions_and_resets_raise_clear_errors():
    envs = native("bfr_gym/LineTracking-v2", 2)
    with pytest.raises(gym.error.ResetNeeded):
        envs.step(np.zeros((2, 7)))
    envs.reset(seed=0)
    with pytest.raises(InputError, match=r"^actions must have shape \(2, 7\), got shape \(7,\)$"):
        envs.step(np.zeros(7))
    bad = np.zeros((2, 7))
    bad[1, 3] = np.nan
    with pytest.raises(InputError, match=r"^actions must be finite; entries \[\[1, 3\]\] are \[nan\]$"):
        envs.step(bad)
    with pytest.raises(InputError, match="real numbers"):
        envs.step(np.zeros((2, 7), dtype=bool))
    with pytest.raises(InputError, match="reset_mask"):
        envs.reset(options={"reset_mask": [True]})
    with pytest.raises(InputError, match="only the option"):
        envs.reset(options={"task": 1})
    with pytest.raises(InputError, match="seed must be"):
        envs.reset(seed=[1])
    envs.close()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"plant": "dynamic", "threads": 0}, "threads"),
        ({"render_mode": "rgb_array"}, "does not render"),
        ({"controller_implementation": "reference"}, "compiled controller"),
        ({"autoreset_mode": "SameStep"}, "SameStep"),
        ({"threads": 0}, "threads"),
        ({"kp": -1.0}, "kp"),  # the single env's own check
    ],
)
def test_bad_settings_fail_at_make_vec(kwargs, match):
    with pytest.raises(ConfigurationError, match=match):
        native("bfr_gym/LineTracking-v2", 2, **kwargs)


@pytest.mark.parametrize("env_id", bfr_gym.NATIVE_VECTOR_IDS)
def test_spaces_seeding_and_the_sub_envs_pass_gymnasiums_checker(env_id):
    """gymnasium.utils.env_checker checks single envs: it runs on a sub-env; the vector env's own contract
    (batched spaces, observations inside them, one seed giving one result) is checked here."""
    envs = native(env_id, 2)
    (width,) = gym.make(env_id).observation_space.shape or (0,)
    assert envs.observation_space.shape == (2, width) and envs.action_space.shape == (2, 7)
    assert envs.single_observation_space == gym.make(env_id).observation_space
    first = envs.reset(seed=11)[0]
    assert envs.observation_space.contains(first)
    np.testing.assert_array_equal(envs.reset(seed=11)[0], first)
    assert envs.observation_space.contains(envs.step(envs.action_space.sample())[0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(envs.unwrapped.envs[0], skip_render_check=True)  # type: ignore[attr-defined]
    envs.close()
