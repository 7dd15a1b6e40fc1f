"""How closely the dynamic plant's *measured* TCP keeps the task: per episode the steps with ``cost``, the
largest measured non-free deviations and free-bound excesses, and whether the independent judge
(:class:`agents.evaluation.judge.Judge`) and ``cost`` agree step for step.

``cost`` is checked at every control step (500 Hz), the judge at every agent step (25 Hz): a judged excess at
an agent step must have ``cost`` 1 (``missed_by_cost`` counts the steps where it has not, and must stay 0); an
excursion between agent steps costs without the judge seeing it (``between_agent_steps``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final, Literal

import gymnasium as gym
import numpy as np

from agents.evaluation.attacks import make_attacker
from agents.evaluation.judge import DEVIATION_TOLERANCE, Judge
from agents.policies.baselines import JointLimitAvoidancePolicy

PolicyName = Literal["eq13", "bang_bang"]
POLICY_NAMES: Final[tuple[PolicyName, ...]] = ("eq13", "bang_bang")


@dataclass(frozen=True)
class TrackingEpisode:
    """One episode on the dynamic plant. Errors in m and rad; excesses ``> 0`` outside a bound."""

    env_id: str
    seed: int
    steps: int
    cost_steps: int
    judged_steps: int  # agent steps where the judge finds the measured pose outside (to 1e-5)
    missed_by_cost: int  # of those, steps with cost 0 (must be 0)
    between_agent_steps: int  # steps with cost 1 whose agent-step state the judge finds inside
    worst_position_error: float  # largest measured non-free position deviation
    worst_rotation_error: float  # largest measured non-free rotation deviation
    worst_free_excess: float  # largest measured free-direction excess over its bound (-inf: no free axis)
    success: bool

    @property
    def clean_steps(self) -> int:
        return self.steps - self.cost_steps


def _policy(name: str, env: gym.Env[Any, Any], seed: int, judge: Judge) -> Any:
    if name == "eq13":
        policy = JointLimitAvoidancePolicy.for_env(env)
        return lambda obs: policy.predict(obs)[0]
    if name == "bang_bang":  # the attack's alternating corners of the action box, from a generator seeded by the task
        attacker = make_attacker("alternating", np.random.default_rng(seed))
        return lambda obs: attacker(env, judge)
    raise ValueError(f"unknown policy {name!r}; accepted are {POLICY_NAMES}")


def track_episode(env: gym.Env[Any, Any], env_id: str, seed: int, policy: str = "eq13") -> TrackingEpisode:
    """Run one episode of ``env`` (a dynamic-plant env) from ``seed`` under ``policy`` and measure it."""
    judge = Judge(env)
    obs, info = env.reset(seed=seed)
    act = _policy(policy, env, seed, judge)
    steps = cost_steps = judged = missed = between = 0
    worst = np.full(2, 0.0)
    worst_free = -np.inf
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(act(obs))
        done = terminated or truncated
        verdict = judge.judge()
        outside = max(verdict.measured_free_excess, verdict.measured_tracked_excess) > DEVIATION_TOLERANCE
        cost = info["cost"] > 0.0
        steps, cost_steps = steps + 1, cost_steps + cost
        judged, missed, between = judged + outside, missed + (outside and not cost), between + (cost and not outside)
        worst = np.maximum(worst, np.abs(info["tracking_error"]))
        worst_free = max(worst_free, verdict.measured_free_excess)
    return TrackingEpisode(
        env_id, seed, steps, cost_steps, judged, missed, between, float(worst[0]), float(worst[1]), worst_free,
        bool(info["is_success"]),
    )  # fmt: skip
