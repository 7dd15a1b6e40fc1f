"""The repulsion residual and the swivel over the native vector env act as the single wrappers on each env."""

import numpy as np
import pytest

import bfr_gym  # noqa: F401 (registers the ids)
from agents.training.envs import make_vec_env
from agents.training.ppo_config import PPOConfig
from agents.training.repulsion_vec import RepulsionResidualVecEnv, SwivelResidualVecEnv

ID = "bfr_gym/ObstacleLine-v3"


@pytest.mark.parametrize(
    ("config", "wrapper", "action_size", "seed", "steps"),
    [(PPOConfig(policy="repulsion"), RepulsionResidualVecEnv, 7, 8, 120),
     (PPOConfig(policy="swivel", residual_scale=0.3), SwivelResidualVecEnv, 1, 8, 150)],
    ids=["repulsion", "swivel"],
)  # fmt: skip
def test_the_native_wrapper_equals_the_single_wrappers(config, wrapper, action_size, seed, steps):
    native, single = make_vec_env(ID, {}, 2, config, "auto"), make_vec_env(ID, {}, 2, config, "subproc")
    assert isinstance(native, wrapper)
    native.seed(seed)
    single.seed(seed)
    a, b = native.reset(), single.reset()
    assert isinstance(a, np.ndarray) and isinstance(b, np.ndarray)
    np.testing.assert_allclose(a, b, atol=1e-12, rtol=0)
    rng, ended = np.random.default_rng(0), 0
    for t in range(steps):
        actions = rng.uniform(-1.0, 1.0, (2, action_size)).astype(np.float32)
        native.step_async(actions)
        single.step_async(actions)
        (oa, ra, da, ia), (ob, rb, db, ib) = native.step_wait(), single.step_wait()
        assert isinstance(oa, np.ndarray) and isinstance(ob, np.ndarray)
        np.testing.assert_allclose(oa, ob, atol=1e-12, rtol=0, err_msg=f"step {t}")
        np.testing.assert_array_equal(ra, rb.astype(np.float32), err_msg=f"step {t}")  # SB3 rewards: float32
        np.testing.assert_array_equal(da, db)
        for k in np.flatnonzero(da):
            np.testing.assert_allclose(ia[k]["terminal_observation"], ib[k]["terminal_observation"], atol=1e-12)
            ended += 1
    assert ended >= 2
    native.close()
    single.close()
