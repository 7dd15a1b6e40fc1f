"""agents/training/ppo.py, agents/common/seeds.py, agents/evaluation/rollouts.py: hyper-parameters, space checks,
metrics."""

import dataclasses
import tempfile

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

import bfr_gym
from agents.common import seeds
from agents.evaluation.rollouts import run_episode, summarise
from agents.policies.baselines import JointLimitAvoidancePolicy, ZeroPolicy
from agents.training.envs import make_training_env
from agents.training.ppo import (
    SHIPPED_POLICIES,
    PolicyMismatchError,
    check_spaces,
    config_of,
    load_policy,
    make_model,
    with_stdout_logger,
)
from agents.training.ppo_config import PPOConfig, field_docs
from agents.training.wrappers import RetryReset
from bfr_gym.errors import ConfigurationError


def test_every_hyperparameter_has_a_docstring():
    docs = field_docs()
    assert set(docs) == {f.name for f in dataclasses.fields(PPOConfig)}
    assert all(len(text) > 10 for text in docs.values())


def test_config_is_frozen_and_overrides_are_checked():
    config = PPOConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.gamma = 0.5  # type: ignore[misc]
    changed = config.with_overrides({"n_steps": 64, "net_arch": [32]})
    assert changed.n_steps == 64 and changed.net_arch == (32,) and config.n_steps == 512
    with pytest.raises(ConfigurationError, match="accepted are"):
        config.with_overrides({"gama": 0.9})
    with pytest.raises(ConfigurationError, match="activation"):
        config.with_overrides({"activation": "sigmoid"})
    with pytest.raises(ConfigurationError, match=r"prior_critical_fraction must be in \(0, 1\)"):
        config.with_overrides({"prior_critical_fraction": 1.0})


def test_model_follows_the_config():
    venv = DummyVecEnv([lambda: make_training_env("bfr_gym/RandomLine-v3", {})])
    config = PPOConfig(n_steps=16, batch_size=16, net_arch=(8, 8), log_std_init=-2.0, policy="mlp")
    model = make_model(venv, config, seed=0, device="cpu")
    assert type(model.policy).__name__ == "ActorCriticPolicy"
    assert model.n_steps == 16 and model.gamma == config.gamma
    assert float(model.policy.log_std.detach().mean()) == pytest.approx(-2.0)
    assert [m.out_features for m in model.policy.mlp_extractor.policy_net if hasattr(m, "out_features")] == [8, 8]
    venv.close()


@pytest.mark.parametrize("verbose", [0, 1])
def test_learning_writes_no_folder_to_the_temp_dir_and_prints_only_when_verbose(tmp_path, monkeypatch, capsys, verbose):
    """SB3's default logger made an empty tempdir/SB3-<date> folder at every learn()."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    venv = DummyVecEnv([lambda: make_training_env("bfr_gym/RandomLine-v3", {})])
    config = PPOConfig(n_steps=16, batch_size=16, n_epochs=1, net_arch=(8,), policy="mlp")
    model = make_model(venv, config, seed=0, device="cpu", verbose=verbose)
    model.learn(16)
    model.save(tmp_path / "model.zip")
    with_stdout_logger(PPO.load(tmp_path / "model.zip", env=venv, device="cpu")).learn(16, reset_num_timesteps=False)
    venv.close()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith("SB3-")] == []
    assert ("total_timesteps" in capsys.readouterr().out) == bool(verbose)


def test_mismatched_spaces_are_refused(tmp_path):
    env = gym.make("bfr_gym/RandomLine-v3")
    foreign = PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=16, batch_size=16, device="cpu")
    with pytest.raises(PolicyMismatchError, match=r"observations Box.*\(3,\).*\(62,\)"):
        check_spaces(foreign, env, "pendulum.zip", "bfr_gym/RandomLine-v3")
    with pytest.raises(ConfigurationError, match="no policy file"):
        load_policy(tmp_path / "missing.zip", env, "bfr_gym/RandomLine-v3")
    (tmp_path / "junk.zip").write_text("not a zip")
    with pytest.raises(ConfigurationError, match="not a stable-baselines3 PPO archive"):
        load_policy(tmp_path / "junk.zip", env, "bfr_gym/RandomLine-v3")
    env.close()


def test_shipped_policy_fits_every_env_of_its_observation_and_is_refused_by_the_others():
    """A lookahead residual: it sees each env's observation plus the lookahead's predictions; the obstacle id's
    observation is longer, so loading it there fails with a clear message instead of acting on the wrong inputs."""
    from agents.policies.residual import augmented_space

    for env_id in bfr_gym.ENV_IDS:
        env = gym.make(env_id)
        if env.observation_space.shape == (62,):
            model = load_policy(SHIPPED_POLICIES["bfr_gym/RandomLine-v3"], env, env_id)
            assert model.observation_space == augmented_space(env) != env.observation_space
        else:
            with pytest.raises(PolicyMismatchError, match=f"does not fit {env_id}"):
                load_policy(SHIPPED_POLICIES["bfr_gym/RandomLine-v3"], env, env_id)
        env.close()


def test_seed_ranges_are_disjoint():
    assert seeds.TRAIN_SEED_END <= seeds.VALIDATION_SEED_START < seeds.TEST_SEED_START
    assert seeds.validation_seeds(1000)[-1] < seeds.TEST_SEED_START
    assert seeds.held_out_seeds(3) == [seeds.TEST_SEED_START + k for k in range(3)]
    seeds.check_training_seed(0, 2)
    with pytest.raises(ConfigurationError):
        seeds.check_training_seed(seeds.TRAIN_SEED_END - 1, 2)


def test_episode_metrics_follow_their_definitions():
    env = gym.make("bfr_gym/RandomLine-v3")
    episode = run_episode(env, ZeroPolicy(), seeds.TEST_SEED_START, record=True)
    assert episode.steps == episode.margins.size
    assert episode.joint_margin == pytest.approx(float(episode.margins.mean()))  # mean over steps
    assert episode.min_joint_margin == pytest.approx(float(episode.margins.min()))
    assert episode.violations == 0
    trajectory = episode.trajectory
    assert trajectory is not None and trajectory.q.shape == (episode.steps + 1, 7)
    if episode.success:
        assert episode.final_position_error <= 1e-3 and episode.final_orientation_error <= 1e-2
    # The joint positions recovered from the observation match the kinematics' TCP.
    tcp, _ = env.unwrapped.kinematics.pose_at(trajectory.q[-1])
    assert np.linalg.norm(tcp - trajectory.tcp_position[-1]) < 1e-4
    summary = summarise([episode, episode])
    assert summary["violations"] == 0 and summary["mean_joint_margin"] == pytest.approx(episode.joint_margin)
    env.close()


@pytest.mark.parametrize("fraction", [0.9, 0.85])
def test_residual_policy_starts_from_its_eq13_prior_and_survives_saving(tmp_path, fraction):
    import torch

    venv = DummyVecEnv(
        [lambda: make_training_env("bfr_gym/RandomLine-v3", {}, margin_reward=3.0, failure_reward=-30.0)]
    )
    weights = venv.envs[0].unwrapped.reward_weights
    assert (weights.margin, weights.failure, weights.success) == (3.0, -30.0, 10.0)
    config = PPOConfig(policy="residual", n_steps=16, batch_size=16, prior_critical_fraction=fraction)
    model = make_model(venv, config, seed=0, device="cpu")
    with torch.no_grad():
        for parameter in model.policy.action_net.parameters():
            parameter.zero_()
    env = gym.make("bfr_gym/RandomLine-v3")
    baseline = JointLimitAvoidancePolicy.for_env(env, critical_fraction=fraction)
    rng = np.random.default_rng(0)
    observations = rng.uniform(-1.0, 1.0, size=(256, 62)).astype(np.float32)  # many joints beyond a
    expected, _ = baseline.predict(observations)
    assert np.abs(expected).max() > 0.5
    actions, _ = model.predict(observations, deterministic=True)
    np.testing.assert_allclose(actions, expected, atol=1e-5)
    model.save(tmp_path / "residual.zip")
    loaded = PPO.load(tmp_path / "residual.zip", device="cpu")
    np.testing.assert_allclose(loaded.predict(observations, deterministic=True)[0], expected, atol=1e-5)
    assert config_of(loaded) == config
    venv.close()
    env.close()


def test_residual_policy_learns_with_state_dependent_noise():
    venv = DummyVecEnv([lambda: make_training_env("bfr_gym/RandomLine-v3", {})])
    config = PPOConfig(policy="residual", n_steps=32, batch_size=16, n_epochs=1, use_sde=True, sde_sample_freq=4)
    model = make_model(venv, config, seed=0, device="cpu")
    model.learn(64)  # a rollout and an update with gSDE's noise
    assert model.num_timesteps == 64
    observations = np.zeros((4, 62), dtype=np.float32)
    actions, _ = model.predict(observations, deterministic=False)
    assert actions.shape == (4, 7) and np.isfinite(actions).all()
    venv.close()


def test_retry_reset_draws_again_only_without_a_seed():
    class Flaky(gym.Env):
        observation_space = gym.spaces.Box(-1, 1, (1,))
        action_space = gym.spaces.Box(-1, 1, (1,))
        calls = 0

        def reset(self, *, seed=None, options=None):
            self.calls += 1
            if self.calls < 3:
                raise ConfigurationError("no feasible random task found")
            return np.zeros(1, dtype=np.float32), {}

    wrapped = RetryReset(Flaky())
    wrapped.reset()
    assert wrapped.retries == 2
    with pytest.raises(ConfigurationError):
        RetryReset(Flaky()).reset(seed=1)


def test_the_config_names_the_policies_and_activations_that_exist():
    """PPOConfig checks its names without torch (agents.training.ppo_config); the classes are in ppo.py."""
    from agents.training.ppo import ACTIVATIONS, POLICY_CLASSES
    from agents.training.ppo_config import ACTIVATION_NAMES, POLICIES

    assert tuple(POLICY_CLASSES) == POLICIES and tuple(ACTIVATIONS) == ACTIVATION_NAMES


def test_a_residual_archive_naming_the_former_module_still_loads(tmp_path, monkeypatch):
    """Archives saved while ResidualPolicy lived in agents/ppo.py store ``agents.ppo.ResidualPolicy``."""
    import base64
    import json
    import zipfile

    import agents.ppo  # noqa: F401  (importable, so the class is pickled by reference to it)
    from agents.training.ppo import ResidualPolicy

    venv = DummyVecEnv([lambda: make_training_env("bfr_gym/RandomLine-v3", {})])
    model = make_model(venv, PPOConfig(policy="residual", n_steps=16, batch_size=16), seed=0, device="cpu")
    monkeypatch.setattr(ResidualPolicy, "__module__", "agents.ppo")  # pickled by reference to the former path
    model.save(tmp_path / "former.zip")
    monkeypatch.undo()
    with zipfile.ZipFile(tmp_path / "former.zip") as archive:
        stored = json.loads(archive.read("data"))["policy_class"]
    pickled = base64.b64decode(stored[":serialized:"])
    assert stored["__module__"] == "agents.ppo" and b"agents.ppo" in pickled and len(pickled) < 200
    loaded = load_policy(tmp_path / "former.zip", venv, "bfr_gym/RandomLine-v3")
    assert type(loaded.policy) is ResidualPolicy
    observations = np.random.default_rng(0).uniform(-1.0, 1.0, size=(8, 62)).astype(np.float32)
    np.testing.assert_array_equal(
        loaded.predict(observations, deterministic=True)[0], model.predict(observations, deterministic=True)[0]
    )
    venv.close()
