"""Distil the privileged witness tracker into an observation-only student by DAgger (ObstacleLine ids).

The teacher (:class:`Teacher`) is :class:`agents.policies.witness.WitnessPolicy` (it reads
``env.unwrapped.witness``, a joint path known to clear the episode's obstacles: not deployable) plus
``teacher_repulsion`` times the obstacle repulsion's push: the residual it asks of the student then leaves the
repulsion's reactive push in place (imitating the witness alone asks the student to cancel it). The student sees
only what a policy sees: a residual on the repulsion in the format of PPOConfig ``policy = "repulsion"``
(:mod:`agents.policies.obstacle_residual`), reading the env's observation with the repulsion's action appended; its
output ``r`` makes the env action ``clip(prior + scale * clip(r, -1, 1), -1, 1)``. It is the action mean of a
stable-baselines3 ``PPO("MlpPolicy")`` actor fitted by supervised regression and saved as a PPO ``.zip`` with its
``bfr_config``, so ``scripts/evaluate.py --model`` and :func:`agents.policies.learned.learned_policy` load it as a
residual PPO, and PPO could fine-tune it.

DAgger (Ross et al. 2011): iteration ``i`` plays fresh training tasks with the teacher acting at a step with
probability ``beta_i = beta * beta_decay ** i``, else the student (``beta = 1`` at ``i = 0``: behaviour cloning);
every visited state gets the target ``clip((teacher - prior) / scale, -1, 1)``, all data are kept and the student
is refitted to them (mean squared error, warm start), then validated as ``scripts/evaluate.py`` plays it.
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import gymnasium as gym
import numpy as np
import torch
from numpy.typing import NDArray
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv

import bfr_gym
from agents.common import seeds
from agents.common.files import write_json
from agents.evaluation.report import task_outcomes
from agents.evaluation.rollouts import Episode, Policy, run_episode
from agents.evaluation.statistics import paired_comparison
from agents.policies.learned import learned_policy
from agents.policies.obstacle_avoidance import ObstacleRepulsionPolicy
from agents.policies.obstacle_residual import RepulsionResidualEnv, augmented
from agents.policies.residual import combine
from agents.policies.witness import WITNESS_GAIN, WitnessPolicy
from agents.training.ppo import make_model
from agents.training.ppo_config import PPOConfig
from bfr_gym.envs.observation import joint_positions
from bfr_gym.errors import ConfigurationError

Observation = NDArray[np.float32]

#: The registered obstacle id.
OBSTACLE_ID: Final = next(i for i in bfr_gym.ENV_IDS if i.startswith("bfr_gym/ObstacleLine-"))
#: Training tasks of run seed ``seed`` start at ``seed * TASKS_PER_SEED`` (disjoint per seed, all below 1,000,000).
TASKS_PER_SEED: Final = 100_000


def _option(default: Any, text: str) -> Any:
    return dataclasses.field(default=default, metadata={"help": text})


@dataclass(frozen=True)
class DistillConfig:
    """One distillation run (each field's ``help`` metadata is its ``--help`` text in ``scripts/distill.py``)."""

    env_id: str = _option(OBSTACLE_ID, "an obstacle id")
    iterations: int = _option(10, "DAgger iterations (collect, aggregate, fit)")
    episodes: int = _option(150, "training tasks played per iteration")
    beta: float = _option(1.0, "teacher's share of the steps in iteration 0")
    beta_decay: float = _option(0.5, "beta_i = beta * beta_decay ** i")
    teacher_repulsion: float = _option(1.0, "weight of the repulsion's push added to the witness (0: the witness)")
    teacher_gain: float = _option(WITNESS_GAIN, "the witness tracker's pull towards its path [1/s]")
    hard_only: bool = _option(True, "label zero residuals on the training tasks the repulsion solves alone")
    residual_scale: float = _option(0.3, "residual at output 1, as a fraction of the joint velocity limits")
    net_arch: tuple[int, ...] = _option((256, 256), "hidden layer sizes")
    activation: str = _option("tanh", "'tanh' or 'relu'")
    learning_rate: float = _option(1e-3, "Adam step size of the fits")
    epochs: int = _option(20, "passes over all data so far per iteration")
    batch_size: int = _option(512, "minibatch of the fits")
    seed: int = _option(0, f"torch/numpy seed; training tasks from seed * {TASKS_PER_SEED:,}")
    validation_episodes: int = _option(200, f"validation tasks after each fit (from {seeds.VALIDATION_SEED_START:,})")
    time_limit_s: float = _option(1800.0, "no new iteration starts once the last one would end past this wall time")

    def __post_init__(self) -> None:
        if min(self.iterations, self.episodes, self.epochs, self.batch_size) < 1 or self.validation_episodes < 0:
            raise ConfigurationError(f"iterations, episodes, epochs, batch_size must be >= 1: {self}")
        if not (0.0 <= self.beta <= 1.0 and 0.0 <= self.beta_decay <= 1.0 and self.residual_scale > 0.0):
            raise ConfigurationError(f"need 0 <= beta, beta_decay <= 1 and residual_scale > 0: {self}")
        seeds.check_training_seed(self.seed * TASKS_PER_SEED, self.iterations * self.episodes)
        if self.iterations * self.episodes > TASKS_PER_SEED:
            raise ConfigurationError(f"at most {TASKS_PER_SEED} training tasks per seed")

    def ppo_config(self) -> PPOConfig:
        """The student's :class:`PPOConfig`: a repulsion residual with this net and scale."""
        return PPOConfig(
            policy="repulsion",
            net_arch=self.net_arch,
            activation=self.activation,
            residual_scale=self.residual_scale,
            batch_size=512,  # a factor of the one env's n_steps (512): what SB3 asks of the model made here
        )


class Teacher:
    """The witness tracker's action plus ``repulsion`` times the obstacle repulsion's push (its action without its
    prior), clipped: the privileged labels (SB3's ``predict``; reads ``env.unwrapped``'s witness and obstacles)."""

    def __init__(
        self,
        env: gym.Env[Any, Any],
        repulsion: float,
        gain: float = WITNESS_GAIN,
        prior: ObstacleRepulsionPolicy | None = None,
    ) -> None:
        self.witness, self.prior, self.weight = (
            WitnessPolicy(env, gain),
            prior or ObstacleRepulsionPolicy(env),
            repulsion,
        )
        base = env.unwrapped
        self.lower, self.upper, self.speed = base.lower_limits, base.upper_limits, base.null_space_speed  # type: ignore[attr-defined]

    def predict(
        self, observation: Observation, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[Observation, Any]:
        action = self.witness.predict(observation)[0].astype(np.float64)
        if self.weight:
            q = joint_positions(np.asarray(observation), self.lower, self.upper)
            action = action + self.weight * self.prior.repulsion(q) / self.speed
        return np.clip(action, -1.0, 1.0).astype(np.float32), state


def make_student(config: DistillConfig, env_kwargs: dict[str, Any] | None = None) -> PPO:
    """A fresh PPO whose actor mean is the student (its output layer starts near 0: the repulsion alone)."""
    kwargs = env_kwargs or {}

    def make() -> gym.Env[Any, Any]:
        return RepulsionResidualEnv(gym.make(config.env_id, **kwargs), config.residual_scale)

    return make_model(DummyVecEnv([make]), config.ppo_config(), config.seed, device="cpu")


def actor_mean(policy: ActorCriticPolicy, obs: torch.Tensor) -> torch.Tensor:
    """The actor's action mean (what ``predict(deterministic=True)`` returns before clipping), differentiable."""
    features = policy.extract_features(obs, policy.pi_features_extractor)
    assert isinstance(features, torch.Tensor)  # one extractor for a Box observation
    mean: torch.Tensor = policy.action_net(policy.mlp_extractor.forward_actor(features))
    return mean


@dataclass
class Dataset:
    """The aggregated states (student inputs) and target residuals."""

    inputs: list[Observation] = dataclasses.field(default_factory=list)
    targets: list[Observation] = dataclasses.field(default_factory=list)

    def arrays(self) -> tuple[Observation, Observation]:
        return np.stack(self.inputs), np.stack(self.targets)


def collect(
    env: gym.Env[Any, Any], student: PPO, task_seeds: Sequence[int], beta: float, config: DistillConfig, data: Dataset
) -> dict[str, Any]:
    """Play ``task_seeds`` with the beta-mixture of :class:`Teacher` and student, labelling every state into ``data``
    (``config``: its scale and teacher); returns the steps, the success rate and the steps the teacher acted on."""
    prior_policy, scale, rng = ObstacleRepulsionPolicy(env), config.residual_scale, np.random.default_rng(task_seeds)
    teacher = Teacher(env, config.teacher_repulsion, config.teacher_gain, prior_policy)
    steps = teacher_steps = successes = 0
    for seed in task_seeds:
        # hard_only: the teacher is the repulsion itself (a zero residual) on the tasks the repulsion solves
        easy = config.hard_only and run_episode(env, prior_policy, int(seed)).success
        obs, _ = env.reset(seed=int(seed))
        done, info = False, dict[str, Any]()
        while not done:
            prior = prior_policy.predict(obs)[0]
            label = prior if easy else teacher.predict(obs)[0]
            x = augmented(obs, prior)
            data.inputs.append(x)
            data.targets.append(np.clip((label - prior) / scale, -1.0, 1.0).astype(np.float32))
            if rng.random() < beta:
                action, teacher_steps = label, teacher_steps + 1
            else:
                with torch.no_grad():
                    out = actor_mean(student.policy, torch.as_tensor(x[None])).numpy()[0]
                action = combine(prior, out, scale)
            obs, _, terminated, truncated, info = env.step(action)
            done, steps = terminated or truncated, steps + 1
        successes += bool(info.get("is_success", False))
    return {"steps": steps, "teacher_steps": teacher_steps, "success_rate": successes / max(1, len(task_seeds))}


def fit(policy: ActorCriticPolicy, inputs: Observation, targets: Observation, config: DistillConfig) -> float:
    """Fit the actor mean to ``targets`` by mean squared error (``config``'s epochs, batch size, step size, seed);
    returns the last epoch's mean loss."""
    params = [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()]
    optimiser = torch.optim.Adam(params, lr=config.learning_rate)
    rng, epochs, batch_size = np.random.default_rng([config.seed, len(inputs)]), config.epochs, config.batch_size
    x, y = torch.as_tensor(inputs), torch.as_tensor(targets)
    policy.set_training_mode(True)
    loss_sum = 0.0
    for _ in range(epochs):
        order, loss_sum = torch.as_tensor(rng.permutation(len(x))), 0.0
        for start in range(0, len(x), batch_size):
            batch = order[start : start + batch_size]
            loss = torch.mean((actor_mean(policy, x[batch]) - y[batch]) ** 2)
            optimiser.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            optimiser.step()
            loss_sum += float(loss.detach()) * len(batch)
    policy.set_training_mode(False)
    return loss_sum / len(x)


def validate(env: gym.Env[Any, Any], model: Any, task_seeds: Sequence[int]) -> list[Episode]:
    """``model`` on ``task_seeds`` as ``scripts/evaluate.py`` plays it (:func:`learned_policy`, deterministic)."""
    policy = learned_policy(env, model)
    return [run_episode(env, policy, int(seed)) for seed in task_seeds]


def reference_outcomes(
    env: gym.Env[Any, Any], task_seeds: Sequence[int], repulsion: float = 1.0, gain: float = WITNESS_GAIN
) -> dict[str, list[dict[str, Any]]]:
    """The repulsion's, the witness's and the :class:`Teacher`'s outcomes on ``task_seeds`` (paired comparisons)."""
    policies: dict[str, Policy] = {"repulsion": ObstacleRepulsionPolicy(env), "witness": WitnessPolicy(env)}
    if repulsion or gain != WITNESS_GAIN:
        policies[f"teacher_{repulsion:g}_{gain:g}"] = Teacher(env, repulsion, gain)
    return {name: task_outcomes([run_episode(env, p, int(s)) for s in task_seeds]) for name, p in policies.items()}


def compare(tasks: Sequence[dict[str, Any]], reference: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Successes, paired wins/losses/sign test against ``reference`` (same seeds), and failures by reason."""
    if [t["seed"] for t in tasks] != [t["seed"] for t in reference]:
        raise ConfigurationError("paired comparison needs the same task seeds in the same order")
    paired = paired_comparison([t["success"] for t in tasks], [t["success"] for t in reference])
    failures = Counter(t["end_reason"] for t in tasks if not t["success"])
    return {
        "successes": sum(bool(t["success"]) for t in tasks),
        "tasks": len(tasks),
        **dataclasses.asdict(paired),
        "failures": dict(failures.most_common()),
    }


def distill(
    config: DistillConfig,
    out: Path,
    reference: dict[str, list[dict[str, Any]]] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run DAgger with ``config``, writing ``model_iter<i>.zip``, ``best_model.zip`` (the highest validation
    success; the earliest on ties) and ``progress.json`` to ``out``; returns what ``progress.json`` holds.
    ``reference``: :func:`reference_outcomes` on the validation seeds, to compare each iteration with."""
    torch.manual_seed(config.seed)
    out.mkdir(parents=True, exist_ok=True)
    env = gym.make(config.env_id, **(env_kwargs or {}))
    student, data = make_student(config, env_kwargs), Dataset()
    first, val_seeds = config.seed * TASKS_PER_SEED, seeds.validation_seeds(config.validation_episodes)
    start, history, best = time.perf_counter(), list[dict[str, Any]](), (-1, -1)
    progress: dict[str, Any] = {"config": dataclasses.asdict(config), "iterations": history}
    for i in range(config.iterations):
        began = time.perf_counter()
        beta = config.beta * config.beta_decay**i
        task_seeds = range(first + i * config.episodes, first + (i + 1) * config.episodes)
        played = collect(env, student, task_seeds, beta, config, data)
        collected = time.perf_counter()
        inputs, targets = data.arrays()
        loss = fit(student.policy, inputs, targets, config)
        fitted = time.perf_counter()
        student.save(out / f"model_iter{i}.zip")
        row: dict[str, Any] = {"iteration": i, "beta": beta, "samples": len(inputs), "loss": loss, **played}
        if val_seeds:
            tasks = task_outcomes(validate(env, student, val_seeds))
            row["validation"] = {k: compare(tasks, v) for k, v in (reference or {}).items()}
            row["validation_successes"] = successes = sum(bool(t["success"]) for t in tasks)
            row["validation_tasks"] = tasks
            if successes > best[0]:
                best = (successes, i)
                student.save(out / "best_model.zip")
        now = time.perf_counter()
        row["seconds"] = {"collect": collected - began, "fit": fitted - collected, "validate": now - fitted}
        row["seconds"]["total"] = now - start
        history.append(row)
        progress.update(best_iteration=best[1], best_validation_successes=best[0], wall_time_s=row["seconds"]["total"])
        write_json(out / "progress.json", progress)
        short = {k: (v["successes"], v["wins"], v["losses"]) for k, v in row.get("validation", {}).items()}
        log(
            f"iter {i}: beta {beta:.3f}, {played['steps']} steps (train success {played['success_rate']:.2f}), "
            f"{len(inputs)} samples, loss {loss:.4f}, validation {row.get('validation_successes')}/{len(val_seeds)} "
            f"(vs reference successes/wins/losses {short}), {row['seconds']['total']:.0f} s"
        )
        if time.perf_counter() - start + (time.perf_counter() - began) > config.time_limit_s:
            log(f"stopping: another iteration would end past {config.time_limit_s:.0f} s")
            break
    env.close()
    return progress
