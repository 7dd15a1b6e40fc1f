"""The compiled measurement (bfr_gym.envs.measurement) against the numpy oracle."""

import gymnasium as gym
import numpy as np
import pytest

import bfr_gym  # noqa: F401
from bfr_gym.envs.base import BoundedRedundancyEnv
from tests.envs import oracle_measurement as oracle


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("bfr_gym/RandomLine-v3", {}),
        ("bfr_gym/LineTracking-v2", {"free_axes": "none"}),
        ("bfr_gym/LineTracking-v2", {"free_axes": "full", "shrink_to_goal": False}),
        ("bfr_gym/LineTracking-v2", {"free_axes": "ry", "plant": "dynamic"}),
    ],
)
def test_measurement_equals_the_reference(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    unwrapped: BoundedRedundancyEnv = env.unwrapped  # type: ignore[assignment]
    rng = np.random.default_rng(0)
    checked = 0
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        for _ in range(60):
            reference_info = oracle.info(unwrapped, info["cost"], info["collision"])
            reference_obs = oracle.observation_of(unwrapped, reference_info)
            # float32 rounding of values equal to ~1e-16 may differ by one unit in the last place
            np.testing.assert_allclose(obs, reference_obs, rtol=2**-23, atol=1e-7)
            assert set(reference_info) <= set(info)
            for key, expected in reference_info.items():
                assert type(info[key]) is type(expected), key
                np.testing.assert_allclose(info[key], expected, atol=1e-12, rtol=0, err_msg=key)
            checked += 1
            obs, _, terminated, truncated, info = env.step(rng.uniform(-0.3, 0.3, 7).astype(np.float32))
            if terminated or truncated:
                break
    assert checked > 60
