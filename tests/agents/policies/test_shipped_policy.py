"""The shipped policy (agents/policies/random_line_ppo.zip) acts exactly as it did when recorded: its first three
actions on three held-out RandomLine-v3 tasks, through the project's loader and the lookahead residual it was
trained as, and the bare network's action on a zero observation, as float32 bit patterns (atol 0).

The values were recorded at commit 58b1566, before ``agents/`` was split into subpackages; any change to the
loader, the residual wrapper, the lookahead or the env that changes an action shows here.
"""

import gymnasium as gym
import numpy as np

import bfr_gym  # noqa: F401
from agents.policies.learned import learned_policy
from agents.training.ppo import SHIPPED_POLICIES, load_policy

ENV = "bfr_gym/RandomLine-v3"
#: Per seed: the policy's actions after reset and after one and two steps, then the network's on zeros.
RECORDED = {
    10000000: (
        (
            "0x1.b0b2a20000000p-3",
            "-0x1.9c0b5a0000000p-4",
            "-0x1.1b09ac0000000p-1",
            "0x1.e8d9bc0000000p-8",
            "0x1.d7546e0000000p-3",
            "-0x1.75cd380000000p-4",
            "-0x1.032ef20000000p-4",
        ),
        (
            "0x1.1b45b20000000p-3",
            "-0x1.f82b1e0000000p-5",
            "-0x1.75df500000000p-2",
            "0x1.c231140000000p-8",
            "0x1.2f23e80000000p-3",
            "-0x1.057f140000000p-4",
            "-0x1.3ec8880000000p-5",
        ),
        (
            "0x1.584e3e0000000p-4",
            "-0x1.48afc20000000p-5",
            "-0x1.e24b040000000p-3",
            "0x1.aa3fd80000000p-8",
            "0x1.7057700000000p-4",
            "-0x1.7d76e80000000p-5",
            "-0x1.a7b0b80000000p-6",
        ),
        (
            "0x1.524a040000000p-9",
            "0x1.36eb2c0000000p-9",
            "0x1.d9a88c0000000p-10",
            "-0x1.8f7ae80000000p-11",
            "-0x1.c34f0c0000000p-10",
            "0x1.166c0e0000000p-10",
            "0x1.dff3f80000000p-10",
        ),
    ),
    10000001: (
        (
            "0x1.b744aa0000000p-3",
            "0x1.9cc50e0000000p-4",
            "-0x1.7e5dfe0000000p-2",
            "-0x1.03d5920000000p-56",
            "0x1.3bca7e0000000p-3",
            "0x1.9e04d00000000p-9",
            "-0x1.6af2fe0000000p-4",
        ),
        (
            "-0x1.764afa0000000p-4",
            "-0x1.3f36b20000000p-5",
            "0x1.38bcfa0000000p-3",
            "-0x1.2fdf720000000p-53",
            "-0x1.f2db9a0000000p-5",
            "-0x1.a984c80000000p-12",
            "0x1.21f99a0000000p-5",
        ),
        (
            "-0x1.e7c7da0000000p-6",
            "-0x1.a81a100000000p-7",
            "0x1.95e4b00000000p-5",
            "0x1.e0f25e0000000p-56",
            "-0x1.438ad40000000p-6",
            "-0x1.8a8f900000000p-13",
            "0x1.7c1d7e0000000p-7",
        ),
        (
            "0x1.524a040000000p-9",
            "0x1.36eb2c0000000p-9",
            "0x1.d9a88c0000000p-10",
            "-0x1.8f7ae80000000p-11",
            "-0x1.c34f0c0000000p-10",
            "0x1.166c0e0000000p-10",
            "0x1.dff3f80000000p-10",
        ),
    ),
    10000002: (
        (
            "0x1.39fd220000000p-4",
            "-0x1.de158a0000000p-3",
            "-0x1.5873c00000000p-2",
            "-0x1.247c2c0000000p-53",
            "0x1.7995740000000p-3",
            "-0x1.28fc6a0000000p-3",
            "-0x1.c014b60000000p-6",
        ),
        (
            "0x1.013c5c0000000p-4",
            "-0x1.595d560000000p-3",
            "-0x1.f812820000000p-3",
            "0x1.2c55160000000p-55",
            "0x1.0f72480000000p-3",
            "-0x1.ad5b200000000p-4",
            "-0x1.7ac6100000000p-6",
        ),
        (
            "0x1.c6bfdc0000000p-5",
            "-0x1.187c620000000p-3",
            "-0x1.9c56a40000000p-3",
            "-0x1.46565e0000000p-57",
            "0x1.b5e1820000000p-4",
            "-0x1.5c9f100000000p-4",
            "-0x1.55ca0c0000000p-6",
        ),
        (
            "0x1.524a040000000p-9",
            "0x1.36eb2c0000000p-9",
            "0x1.d9a88c0000000p-10",
            "-0x1.8f7ae80000000p-11",
            "-0x1.c34f0c0000000p-10",
            "0x1.166c0e0000000p-10",
            "0x1.dff3f80000000p-10",
        ),
    ),
}


def _hex(action: np.ndarray) -> tuple[str, ...]:
    return tuple(float(a).hex() for a in np.asarray(action).ravel())


def test_the_shipped_policy_acts_as_recorded():
    env = gym.make(ENV)
    model = load_policy(SHIPPED_POLICIES[ENV], env, ENV)
    policy = learned_policy(env, model)
    for seed, recorded in RECORDED.items():
        obs, _ = env.reset(seed=seed)
        for expected in recorded[:3]:
            action, _ = policy.predict(obs, deterministic=True)
            assert _hex(action) == expected
            obs, *_ = env.step(action)
        shape = model.observation_space.shape
        assert shape is not None
        zeros = np.zeros(shape, dtype=np.float32)
        assert _hex(model.predict(zeros, deterministic=True)[0]) == recorded[3]
    env.close()
