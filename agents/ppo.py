"""PPO (stable-baselines3, torch) for the bfr_gym environments: the hyper-parameters in one place
(:class:`PPOConfig`), model construction, the residual policy, and loading a saved
policy with a check that it fits the environment.

Why these defaults (RandomLine-v2: episodes of 100-300 agent steps at 25 Hz, reward about +10 on success
and -10 on failure plus small per-step shaping, observations of 62 entries in [-1, 1], actions of 7
entries in [-1, 1] scaled to the joint velocity limits). Measured on this 2-core machine; every run is in
``agents/policies/README.md``:

* ``policy = "lookahead"``, ``residual_scale = 0.5``: the action is a residual on
  :class:`agents.lookahead.LookaheadPolicy` (eq. 13 plus a look along the rest of the path), so training
  starts from the best hand-coded policy (held-out success 0.966 against eq. 13's 0.940). A residual on eq. 13
  alone (``"residual"``) kept its prior's success in every run; a plain MLP (``"mlp"``) did not reach the
  zero policy's.
* ``margin_reward = 0``, ``gamma = 0.999``, ``gae_lambda = 0.98``: the outcome (+-10 at the episode's end)
  is the reward. Per-step margin rewards raised the joint margin and lowered success in every run; with
  gamma 0.99 the outcome weighs 0.08 at an action 250 steps before it, with 0.999 0.78.
* ``residual_gate = 0.05``: the residual and its noise act only where the lookahead predicts a joint margin
  below 0.05 (agents.residual.gate); elsewhere the lookahead rarely fails (the predicted margin is < 0 on
  2 % of its successes' steps and in 93 % of its failures).
* ``hard_fraction = 0.5``: half of the training episodes replay a training task the lookahead fails
  (``scripts/train.py --hard-seeds``, 665 of seeds 0-17,999 shipped), so each rollout sees failures.
* ``log_std_init = -2`` (std 0.14): the null-space velocity is ``action * qdot_max``; std 1 (SB3's default)
  or 0.37 drives joints into their limits and fails tasks the prior solves.
* ``n_steps = 512`` on 16 native envs, ``batch_size = 1024``, ``target_kl = 0.02``, ``learning_rate = 1e-4``:
  rollouts of 8192 steps (about 40 episodes) with small, KL-limited updates (on 2 envs, 2048-step rollouts
  with a step size of 3e-4 drifted below the prior's success).
* A small tanh MLP (64, 64) for actor and critic: the inputs are already normalised, no VecNormalize is
  needed, so a saved ``.zip`` is the whole policy.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.distributions import Distribution, StateDependentNoiseDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import PyTorchObs
from stable_baselines3.common.vec_env import VecEnv

from agents.seeds import DEFAULT_ENV_ID
from bfr_gym.envs.observation import SLICES
from bfr_gym.errors import ConfigurationError
from bfr_gym.robot.catalog import load_robot

#: Policies shipped with the package, by env id (trained by scripts/train.py; see agents/policies/README.md).
SHIPPED_POLICIES: Final = {DEFAULT_ENV_ID: Path(__file__).resolve().parent / "policies" / "random_line_ppo.zip"}


class PolicyMismatchError(ConfigurationError):
    """A saved policy's observation or action space differs from the environment's."""


@dataclass(frozen=True)
class PPOConfig:
    """Hyper-parameters of PPO and of its policy network (each field's docstring is its ``--help`` text)."""

    learning_rate: float = 1e-4
    """Adam step size (constant)."""
    n_steps: int = 512
    """Steps collected per env between updates (the rollout is ``n_steps * n_envs`` long)."""
    batch_size: int = 1024
    """Minibatch size of each gradient step."""
    n_epochs: int = 10
    """Passes over each rollout."""
    gamma: float = 0.999
    """Discount factor per agent step (0.04 s)."""
    gae_lambda: float = 0.98
    """GAE bias-variance trade-off."""
    clip_range: float = 0.2
    """PPO's ratio clipping."""
    ent_coef: float = 0.0
    """Entropy bonus weight (0: the state-independent std is learned from the reward alone)."""
    vf_coef: float = 0.5
    """Value-loss weight."""
    max_grad_norm: float = 0.5
    """Gradient-norm clipping."""
    target_kl: float | None = 0.02
    """Stop an update's epochs early when the approximate KL divergence exceeds this (None: never)."""
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layer sizes, the same for the actor and the critic (separate networks)."""
    activation: str = "tanh"
    """Hidden activation: 'tanh' or 'relu'."""
    log_std_init: float = -2.0
    """Initial log standard deviation of the Gaussian actions (-2: std 0.14)."""
    policy: str = "lookahead"
    """'mlp': the network's output is the action mean; 'residual': it is added to the eq. (13) joint-limit
    avoidance computed from the observation (the output layer starts near 0, so training starts from that
    prior); 'lookahead': the env is wrapped in agents.residual.LookaheadResidualEnv, the action is a residual
    on agents.lookahead.LookaheadPolicy and the observation adds its predictions; 'repulsion' (obstacle ids):
    the env is wrapped in agents.obstacle_residual.RepulsionResidualEnv, the action is a residual on the
    obstacle repulsion (agents.obstacle_avoidance) and the observation adds its action."""
    use_sde: bool = False
    """Generalised state-dependent exploration (SB3's gSDE): noise that stays the same for sde_sample_freq
    steps, so a small exploration drifts the arm consistently instead of averaging out step by step."""
    sde_sample_freq: int = -1
    """gSDE only: resample the noise every this many steps (-1: once per rollout)."""
    residual_scale: float = 0.5
    """'lookahead' and 'repulsion': the residual's size at action 1, as a fraction of the joint velocity limits."""
    residual_cost: float = 0.0
    """'lookahead', training only: per-step penalty times mean((gate * residual)^2), the residual that acts."""
    residual_gate: float = 0.05
    """'lookahead' only: the residual acts only where the lookahead predicts a joint margin below this, fully
    at a predicted limit (agents.residual.gate); 0: everywhere. Its exploration noise is gated with it."""
    hard_fraction: float = 0.5
    """'lookahead', training only: probability that a training episode replays one of the training tasks the
    lookahead fails (train.py --hard-seeds, from agents.screening)."""
    prior_critical_fraction: float = 0.85
    """'residual' only: ``a`` of the eq. (13) prior, the fraction of each joint's range beyond which it pushes
    the joint back (the paper's and the baseline's: 0.9; 0.85 gave the best validation results, as a
    prior and after training: agents/policies/README.md)."""
    margin_reward: float | None = 0.0
    """Training only: weight of the per-step joint-margin reward (the env's RewardWeights.margin, default 1);
    None keeps the env's. Evaluations use the env's own reward."""
    failure_reward: float | None = None
    """Training only: the reward of a failed episode (the env's RewardWeights.failure, -10); None keeps the
    env's. With margin_reward 25 an episode's margin terms add up to about 20, as much as the whole
    success/failure swing; -40 was tried to stop margin being bought with failures: it kept the baseline's
    success but also its margin (agents/policies/README.md). Evaluations use the env's own reward."""
    cost_penalty: float = 0.0
    """Training only: subtracted from the reward for every step with info['cost'] > 0 (a deviation outside
    its bound: on the kinematic plant the env stops before one (bound_stop), so this matters only for the
    dynamic plant's servo lag)."""

    def __post_init__(self) -> None:
        if self.policy not in POLICY_CLASSES:
            raise ConfigurationError(f"policy must be one of {sorted(POLICY_CLASSES)}, got {self.policy!r}")
        if self.activation not in ACTIVATIONS:
            raise ConfigurationError(f"activation must be one of {sorted(ACTIVATIONS)}, got {self.activation!r}")
        for name in ("n_steps", "batch_size", "n_epochs"):
            if int(getattr(self, name)) < 1:
                raise ConfigurationError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        if (
            not 0.0 <= self.hard_fraction <= 1.0
            or self.residual_scale <= 0.0
            or self.residual_cost < 0.0
            or not 0.0 <= self.residual_gate < 1.0
        ):
            raise ConfigurationError(
                f"need 0 <= hard_fraction <= 1, residual_scale > 0, residual_cost >= 0, 0 <= residual_gate < 1; got "
                f"{self.hard_fraction}, {self.residual_scale}, {self.residual_cost}, {self.residual_gate}"
            )
        if not 0.0 < self.prior_critical_fraction < 1.0:
            raise ConfigurationError(f"prior_critical_fraction must be in (0, 1), got {self.prior_critical_fraction!r}")
        if not 0.0 < self.gamma <= 1.0 or not 0.0 <= self.gae_lambda <= 1.0:
            raise ConfigurationError(
                f"need 0 < gamma <= 1 and 0 <= gae_lambda <= 1, got {self.gamma} and {self.gae_lambda}"
            )

    def with_overrides(self, overrides: dict[str, Any]) -> PPOConfig:
        """A copy with ``overrides`` (field name -> value) applied; unknown names raise."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ConfigurationError(f"unknown hyper-parameters {unknown}; accepted are {sorted(names)}")
        values = dict(overrides)
        if "net_arch" in values:
            values["net_arch"] = tuple(int(v) for v in values["net_arch"])
        return dataclasses.replace(self, **values)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly field values."""
        values = dataclasses.asdict(self)
        values["net_arch"] = list(self.net_arch)
        return values


ACTIVATIONS: dict[str, type[torch.nn.Module]] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}


class ResidualPolicy(ActorCriticPolicy):
    """Actor-critic whose Gaussian mean is ``network(obs) + eq. 13 (obs)``.

    The prior is :class:`agents.baselines.JointLimitAvoidancePolicy` in torch: ``K (a q_lim,i - q_i) /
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
        mid, half = 0.5 * (lower + upper), 0.5 * (upper - lower)  # as agents.baselines and eq. 13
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


#: Fields that only shape the training envs' reward: these may change when a run is resumed.
TRAINING_REWARD_FIELDS: Final = ("margin_reward", "failure_reward", "cost_penalty", "residual_cost", "hard_fraction")

#: ``PPOConfig.policy`` -> policy class.
POLICY_CLASSES: dict[str, type[ActorCriticPolicy]] = {
    "mlp": ActorCriticPolicy,
    "residual": ResidualPolicy,
    "lookahead": ActorCriticPolicy,
    "repulsion": ActorCriticPolicy,
}


def field_docs() -> dict[str, str]:
    """Each :class:`PPOConfig` field's docstring, read from the source (for ``--help``)."""
    tree = ast.parse(inspect.getsource(PPOConfig))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for node, following in itertools.pairwise(body):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(following, ast.Expr)
            and isinstance(following.value, ast.Constant)
            and isinstance(following.value.value, str)
        ):
            docs[node.target.id] = following.value.value
    return docs


def describe_config(config: PPOConfig) -> str:
    """One line per hyper-parameter: name, value, docstring."""
    docs = field_docs()
    return "\n".join(f"  {name} = {value!r}: {docs.get(name, '')}" for name, value in config.as_dict().items())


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
    expected = env.observation_space
    if config is not None and config.policy == "lookahead" and not isinstance(env, VecEnv):
        from agents.residual import augmented_space

        expected = augmented_space(env)  # the model sees the env's observation plus the lookahead's
    elif config is not None and config.policy == "repulsion" and not isinstance(env, VecEnv):
        from agents import obstacle_residual

        expected = obstacle_residual.augmented_space(env)  # plus the repulsion's action
    if model.observation_space != expected:
        problems.append(f"observations {model.observation_space} (the env gives {expected})")
    if model.action_space != env.action_space:
        problems.append(f"actions {model.action_space} (the env takes {env.action_space})")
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
