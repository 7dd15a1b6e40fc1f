"""PPO's hyper-parameters in one place (:class:`PPOConfig`), without torch: model construction, the residual
policy and loading are :mod:`agents.training.ppo`.

Why these defaults (RandomLine-v3: episodes of 100-300 agent steps at 25 Hz, reward about +10 on success
and -10 on failure plus small per-step shaping, observations of 62 entries in [-1, 1], actions of 7
entries in [-1, 1] scaled to the joint velocity limits). Measured on this 2-core machine; every run is in
``agents/policies/README.md``:

* ``policy = "lookahead"``, ``residual_scale = 0.5``: the action is a residual on
  :class:`agents.policies.lookahead.LookaheadPolicy` (eq. 13 plus a look along the rest of the path), so training
  starts from the best hand-coded policy (held-out success 0.966 against eq. 13's 0.940). A residual on eq. 13
  alone (``"residual"``) kept its prior's success in every run; a plain MLP (``"mlp"``) did not reach the
  zero policy's.
* ``margin_reward = 0``, ``gamma = 0.999``, ``gae_lambda = 0.98``: the outcome (+-10 at the episode's end)
  is the reward. Per-step margin rewards raised the joint margin and lowered success in every run; with
  gamma 0.99 the outcome weighs 0.08 at an action 250 steps before it, with 0.999 0.78.
* ``residual_gate = 0.05``: the residual and its noise act only where the lookahead predicts a joint margin
  below 0.05 (agents.policies.residual.gate); elsewhere the lookahead rarely fails (the predicted margin is < 0 on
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
from typing import Any, Final

from bfr_gym.errors import ConfigurationError

#: ``PPOConfig.policy`` values (:data:`agents.training.ppo.POLICY_CLASSES` maps each to its policy class).
POLICIES: Final = ("mlp", "residual", "lookahead", "repulsion", "swivel")
#: ``PPOConfig.activation`` values (:data:`agents.training.ppo.ACTIVATIONS` maps each to its torch module).
ACTIVATION_NAMES: Final = ("tanh", "relu")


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
    prior); 'lookahead': the env is wrapped in agents.policies.residual.LookaheadResidualEnv, the action is a residual
    on agents.policies.lookahead.LookaheadPolicy and the observation adds its predictions; 'repulsion' (obstacle ids):
    the env is wrapped in agents.policies.obstacle_residual.RepulsionResidualEnv, the action is a residual on the
    obstacle repulsion (agents.policies.obstacle_avoidance) and the observation adds its action; 'swivel' (obstacle
    ids): agents.policies.swivel_residual.SwivelResidualEnv, one action, a swing along the arm's self-motion added
    to the repulsion's, and the observation adds the repulsion's action and the self-motion's direction."""
    use_sde: bool = False
    """Generalised state-dependent exploration (SB3's gSDE): noise that stays the same for sde_sample_freq
    steps, so a small exploration drifts the arm consistently instead of averaging out step by step."""
    sde_sample_freq: int = -1
    """gSDE only: resample the noise every this many steps (-1: once per rollout)."""
    residual_scale: float = 0.5
    """'lookahead', 'repulsion' and 'swivel': the residual's size at action 1, as a fraction of the joint velocity
    limits ('swivel': of the fastest joint's)."""
    residual_cost: float = 0.0
    """'lookahead', training only: per-step penalty times mean((gate * residual)^2), the residual that acts."""
    residual_gate: float = 0.05
    """'lookahead' only: the residual acts only where the lookahead predicts a joint margin below this, fully
    at a predicted limit (agents.policies.residual.gate); 0: everywhere. Its exploration noise is gated with it."""
    hard_fraction: float = 0.5
    """'lookahead', training only: probability that a training episode replays one of the training tasks the
    lookahead fails (train.py --hard-seeds, from agents.training.screening)."""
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
        if self.policy not in POLICIES:
            raise ConfigurationError(f"policy must be one of {sorted(POLICIES)}, got {self.policy!r}")
        if self.activation not in ACTIVATION_NAMES:
            raise ConfigurationError(f"activation must be one of {sorted(ACTIVATION_NAMES)}, got {self.activation!r}")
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


#: Fields that only shape the training envs' reward: these may change when a run is resumed.
TRAINING_REWARD_FIELDS: Final = ("margin_reward", "failure_reward", "cost_penalty", "residual_cost", "hard_fraction")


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
