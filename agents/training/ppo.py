"""PPO (stable-baselines3, torch) for the bfr_gym environments: model construction from a
:class:`~agents.training.ppo_config.PPOConfig`, the residual policy, and loading a saved policy with a check that
it fits the environment."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Final

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.distributions import Distribution, StateDependentNoiseDistribution
from stable_baselines3.common.logger import HumanOutputFormat, Logger
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import PyTorchObs
from stable_baselines3.common.vec_env import VecEnv

from agents.common.seeds import DEFAULT_ENV_ID
from agents.training.ppo_config import PPOConfig
from bfr_gym.envs.observation import SLICES
from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.catalog import load_robot

#: Policies shipped with the package, by env id (trained by scripts/train.py; see agents/policies/README.md).
SHIPPED_POLICIES: Final = {DEFAULT_ENV_ID: Path(__file__).resolve().parents[1] / "policies" / "random_line_ppo.zip"}


class PolicyMismatchError(ConfigurationError):
    """A saved policy's observation or action space differs from the environment's."""


ACTIVATIONS: dict[str, type[torch.nn.Module]] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}


class ResidualPolicy(ActorCriticPolicy):
    """Actor-critic whose Gaussian mean is ``network(obs) + eq. 13 (obs)``.

    The prior is :class:`agents.policies.baselines.JointLimitAvoidancePolicy` in torch: ``K (a q_lim,i - q_i) /
    qdot_n,max`` for joints beyond ``a`` of their range, from the observation's ``q / q_max``, clipped to
    [-1, 1]. Its constants are constructor arguments, so a saved model rebuilds the same prior.

    Args:
        critical_fraction: ``a`` of eq. (13).
        gain: ``K_n`` [1/s].
        null_space_speed: The env's ``qdot_n`` per unit action [rad/s], (7,); default the velocity limits.
        position_limits: The robot's ``(lower, upper)`` [rad], each (7,); default the default robot's.
    """

    _upper: torch.Tensor
    _mid: torch.Tensor
    _half: torch.Tensor
    _high: torch.Tensor
    _low: torch.Tensor
    _speed: torch.Tensor

    def __init__(
        self,
        *args: Any,
        critical_fraction: float = 0.9,
        gain: float = 10.0,
        null_space_speed: list[float] | None = None,
        position_limits: tuple[list[float], list[float]] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        default = load_robot()
        lower, upper = (default.lower, default.upper) if position_limits is None else np.array(position_limits)
        speed = default.velocity_limits if null_space_speed is None else np.asarray(null_space_speed, dtype=float)
        self.critical_fraction, self.gain = critical_fraction, gain
        self.null_space_speed = [float(v) for v in speed]
        self.position_limits = ([float(v) for v in lower], [float(v) for v in upper])
        mid, half = 0.5 * (lower + upper), 0.5 * (upper - lower)  # as agents.policies.baselines and eq. 13
        # _upper, _high, _low and _speed are saved in the model files; _mid and _half follow from the arguments.
        self.register_buffer("_upper", torch.as_tensor(upper, dtype=torch.float32))
        self.register_buffer("_mid", torch.as_tensor(mid, dtype=torch.float32), persistent=False)
        self.register_buffer("_half", torch.as_tensor(half, dtype=torch.float32), persistent=False)
        self.register_buffer("_high", torch.as_tensor(mid + critical_fraction * half, dtype=torch.float32))
        self.register_buffer("_low", torch.as_tensor(mid - critical_fraction * half, dtype=torch.float32))
        self.register_buffer("_speed", torch.as_tensor(speed, dtype=torch.float32))
        self._prior = torch.zeros(1)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data: dict[str, Any] = super()._get_constructor_parameters()
        data.update(
            critical_fraction=self.critical_fraction,
            gain=self.gain,
            null_space_speed=self.null_space_speed,
            position_limits=self.position_limits,
        )
        return data

    def prior(self, obs: PyTorchObs) -> torch.Tensor:
        """Eq. (13) as actions, (batch, 7)."""
        assert isinstance(obs, torch.Tensor), "Box observations only"
        q = self._mid + obs[..., SLICES["joint_position"]].float() * self._half
        zero = torch.zeros_like(q)
        push = torch.where(q > self._high, self._high - q, torch.where(q < self._low, self._low - q, zero))
        return torch.clamp(self.gain * push / self._speed, -1.0, 1.0)

    def forward(
        self, obs: torch.Tensor, deterministic: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        self._prior = self.prior(obs)
        return super().forward(obs, deterministic)  # type: ignore[no-any-return]

    def evaluate_actions(
        self, obs: PyTorchObs, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        self._prior = self.prior(obs)
        return super().evaluate_actions(obs, actions)  # type: ignore[no-any-return]

    def get_distribution(self, obs: PyTorchObs) -> Distribution:
        self._prior = self.prior(obs)
        return super().get_distribution(obs)

    def _get_action_dist_from_latent(self, latent_pi: torch.Tensor) -> Distribution:
        mean = self.action_net(latent_pi) + self._prior
        if isinstance(self.action_dist, StateDependentNoiseDistribution):  # gSDE: the noise depends on latent_pi
            return self.action_dist.proba_distribution(mean, self.log_std, latent_pi)
        return self.action_dist.proba_distribution(mean, self.log_std)


#: ``PPOConfig.policy`` -> policy class.
POLICY_CLASSES: dict[str, type[ActorCriticPolicy]] = {
    "mlp": ActorCriticPolicy,
    "residual": ResidualPolicy,
    "lookahead": ActorCriticPolicy,
    "repulsion": ActorCriticPolicy,
    "swivel": ActorCriticPolicy,
}


def make_model(env: VecEnv, config: PPOConfig, seed: int, device: str = "auto", verbose: int = 0) -> PPO:
    """A fresh PPO on ``env`` with ``config``."""
    policy_kwargs = {
        "net_arch": {"pi": list(config.net_arch), "vf": list(config.net_arch)},
        "activation_fn": ACTIVATIONS[config.activation],
        "log_std_init": config.log_std_init,
    }
    if config.policy == "residual":  # the prior reads the env's robot
        lower, upper = env.get_attr("lower_limits")[0], env.get_attr("upper_limits")[0]
        policy_kwargs["critical_fraction"] = config.prior_critical_fraction
        policy_kwargs["null_space_speed"] = [float(v) for v in env.get_attr("null_space_speed")[0]]
        policy_kwargs["position_limits"] = ([float(v) for v in lower], [float(v) for v in upper])
    model = PPO(
        POLICY_CLASSES[config.policy],
        env,
        learning_rate=config.learning_rate,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        clip_range=config.clip_range,
        ent_coef=config.ent_coef,
        vf_coef=config.vf_coef,
        max_grad_norm=config.max_grad_norm,
        target_kl=config.target_kl,
        use_sde=config.use_sde,
        sde_sample_freq=config.sde_sample_freq,
        policy_kwargs=policy_kwargs,
        seed=seed,
        device=device,
        verbose=verbose,
    )
    model.__dict__["bfr_config"] = config.as_dict()  # saved with the model: a resumed run knows its settings
    return with_stdout_logger(model, verbose)


def with_stdout_logger(model: PPO, verbose: int = 0) -> PPO:
    """``model`` with a logger that writes SB3's progress table to stdout when ``verbose`` and nothing else: SB3's
    default logger makes an empty ``tempdir/SB3-<date and time>`` folder at every ``learn``."""
    model.set_logger(Logger(folder=None, output_formats=[HumanOutputFormat(sys.stdout)] if verbose else []))
    return model


def config_of(model: PPO) -> PPOConfig | None:
    """The :class:`PPOConfig` a model was made with (``None`` for a model not made by :func:`make_model`)."""
    values = getattr(model, "bfr_config", None)
    if not isinstance(values, dict):
        return None
    return PPOConfig().with_overrides(values)


def check_spaces(model: PPO, env: gym.Env[Any, Any] | VecEnv, source: str, env_id: str) -> None:
    """Raise :class:`PolicyMismatchError` unless ``model``'s spaces equal ``env``'s."""
    problems = []
    config = config_of(model)
    expected, expected_action = env.observation_space, env.action_space
    if config is not None and config.policy == "lookahead" and not isinstance(env, VecEnv):
        from agents.policies.residual import augmented_space

        expected = augmented_space(env)  # the model sees the env's observation plus the lookahead's
    elif config is not None and config.policy == "repulsion" and not isinstance(env, VecEnv):
        from agents.policies import obstacle_residual

        expected = obstacle_residual.augmented_space(env)  # plus the repulsion's action
    elif config is not None and config.policy == "swivel" and not isinstance(env, VecEnv):
        from agents.policies import swivel_residual

        expected = swivel_residual.augmented_space(env)  # plus the repulsion's action and the self-motion
        expected_action = swivel_residual.ACTION_SPACE
    if model.observation_space != expected:
        problems.append(f"observations {model.observation_space} (the env gives {expected})")
    if model.action_space != expected_action:
        problems.append(f"actions {model.action_space} (the env takes {expected_action})")
    if problems:
        raise PolicyMismatchError(
            f"the policy in {source} does not fit {env_id}: it was trained for " + " and ".join(problems)
        )


def load_policy(path: Path, env: gym.Env[Any, Any] | VecEnv, env_id: str, device: str = "cpu") -> PPO:
    """Load a PPO ``.zip`` and check that its spaces are ``env``'s.

    Raises:
        ConfigurationError: if the file is missing or not a stable-baselines3 PPO archive.
        PolicyMismatchError: if the observation or action space differs from ``env``'s.
    """
    if not path.is_file():
        raise ConfigurationError(f"no policy file at {path}")
    try:
        model = PPO.load(path, device=device)
    except Exception as exc:  # SB3 raises many kinds for a foreign or broken archive
        raise ConfigurationError(f"{path} is not a stable-baselines3 PPO archive: {exc}") from exc
    check_spaces(model, env, str(path), env_id)
    return model
