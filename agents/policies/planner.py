"""A search planner for one RandomLine task: an upper-bound reference, **not a policy**.

:class:`SearchPlanner` sees the simulator: it rolls the env itself out, returns to earlier states with
``env.unwrapped.snapshot()`` / ``restore()`` and keeps the first action sequence that succeeds. What it
reaches shows how much of the eq. 13 baseline's gap a policy could close at most; it cannot be deployed,
because a policy sees one observation at a time and cannot try the future. The env is deterministic, so
replaying :attr:`~agents.policies.plans.Plan.actions` from ``reset(seed=seed)`` (with
:class:`~agents.policies.plans.ReplayPolicy`) repeats the outcome.

Search, in order, each candidate a rollout to the episode's end, from reset or from a snapshot:

1. eq. 13 (``a``, ``K_n``) variants, the paper's (0.9, 10 1/s) first;
2. *steering* policies held for the whole episode: eq. 13 projected into the null space of the full
   Jacobian, plus a joint velocity ``J^# v`` that drives each free deviation towards a corner of its box
   (``u`` in {-1, 0, 1} per free axis, times the bound), plus a self-motion speed ``c`` along the null
   vector. Raw joint-space biases work less well: once one free axis sits at its bound, the controller
   scales the whole ``q̇_n`` back, so the other free axes stop moving too. On the obstacle ids, stage 1 also
   tries tracking the sampler's witness (:mod:`agents.policies.witness`) second, the best hand-coded policy
   (:mod:`agents.policies.obstacle_avoidance`) third, and eq. 13 plus its obstacle
   repulsion (each influence distance, alone and with each swivel speed), and half the repairs add one;
3. repair: from snapshots a few steps to 160 steps before the best rollouts' failures, switch to a random
   steering policy (a beam of the rollouts that got furthest), until the per-task budget is spent.

:func:`agents.policies.feasibility.wrist_reach_check` proves some tasks infeasible for every policy (the elbow cannot
bend enough).
Randomness comes only from a ``numpy`` Generator seeded with the task seed; budgets count env steps, so
a plan does not depend on the machine's speed unless the time cap (a safety net) is reached.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from agents.common.outcomes import end_reason
from agents.common.seeds import DEFAULT_ENV_ID
from agents.policies.feasibility import wrist_reach_check
from agents.policies.obstacle_avoidance import ObstacleRepulsionPolicy, RepulsionConfig
from agents.policies.plans import Plan, PlannerConfig
from agents.policies.witness import WitnessPolicy
from bfr_gym.control.equations import joint_limit_avoidance
from bfr_gym.control.linalg import damped_pseudo_inverse
from bfr_gym.envs.base import BoundedRedundancyEnv, EnvSnapshot
from bfr_gym.envs.observation import SLICES, joint_positions
from bfr_gym.envs.obstacle_line import ObstacleLineEnv
from bfr_gym.robot.kinematics import Kinematics

FloatArray = NDArray[np.float64]
Observation = NDArray[np.float32]


@dataclass(frozen=True)
class _Steer:
    """A steering policy (stage 1 when ``corner`` is None, else stage 2; see the module docstring).

    ``critical_fraction``/``gain`` are eq. 13's ``a`` and ``K_n`` [1/s]; ``corner`` the target of each free
    deviation as a fraction of its bound (k,); ``swivel`` the self-motion speed ``c`` [rad/s].
    """

    critical_fraction: float
    gain: float
    corner: tuple[float, ...] | None = None
    swivel: float = 0.0
    project: bool = True
    #: Influence distance of the obstacle repulsion added (:mod:`agents.policies.obstacle_avoidance`) [m]; 0: none.
    repel: float = 0.0
    #: Act as the obstacle ids' best hand-coded policy (:class:`ObstacleRepulsionPolicy`'s defaults) instead.
    hand_coded: bool = False
    #: Track the obstacle sampler's witness (:class:`WitnessPolicy`) instead.
    witness: bool = False

    def describe(self) -> str:
        if self.witness:
            return "tracking the obstacle sampler's witness (agents.policies.witness)"
        if self.hand_coded:
            return "the best hand-coded policy (agents.policies.obstacle_avoidance, its defaults)"
        eq13 = f"eq. 13 a={self.critical_fraction} K_n={self.gain:g}"
        if self.repel:
            eq13 += f" + obstacle repulsion within {self.repel:g} m"
        if self.corner is None:
            return eq13
        kind = "null-space " if self.project else ""
        return f"{kind}{eq13}, deviations to {self.corner} of their bounds, swivel {self.swivel:g} rad/s"


@dataclass
class _Rollout:
    """Actions and the state before each of them; ``snapshots``/``observations`` have one entry more."""

    actions: list[NDArray[np.float32]]
    snapshots: list[EnvSnapshot]
    observations: list[Observation]
    margins: list[float]
    info: dict[str, Any] = field(default_factory=dict)
    success: bool = False

    @property
    def steps(self) -> int:
        return len(self.actions)

    def score(self) -> tuple[int, float]:
        """Further first, then the mean joint margin of the last 10 steps: the rollout to build on."""
        return self.steps, float(np.mean(self.margins[-10:])) if self.margins else 0.0


class SearchPlanner:
    """Finds an action sequence that solves one task by rollouts of the env (see the module docstring).

    Args:
        env_id: A ``bfr_gym`` id; its ``max_episode_steps`` bounds every rollout.
        env_kwargs: Keyword arguments for ``gymnasium.make``.
        config: Search settings and budgets.
    """

    def __init__(
        self,
        env_id: str = DEFAULT_ENV_ID,
        env_kwargs: dict[str, Any] | None = None,
        config: PlannerConfig | None = None,
    ) -> None:
        import bfr_gym  # noqa: F401  (registers the ids, also in worker processes)

        self.config = config or PlannerConfig()
        self.env = gym.make(env_id, **(env_kwargs or {}))
        base = self.env.unwrapped
        assert isinstance(base, BoundedRedundancyEnv)
        self.base = base
        spec = self.env.spec
        self.max_steps = spec.max_episode_steps if spec is not None and spec.max_episode_steps else 10**6
        self.kinematics = Kinematics(base.arm)  # own cache: the env's stays untouched
        self.lower, self.upper, self.speed = base.lower_limits, base.upper_limits, base.null_space_speed
        #: Obstacle repulsions by influence distance, for the obstacle ids (empty, and never used, elsewhere).
        self._repulsion: dict[float, ObstacleRepulsionPolicy] = {}
        self._hand_coded: ObstacleRepulsionPolicy | None = None
        self._witness: WitnessPolicy | None = None
        if isinstance(base, ObstacleLineEnv):
            self._hand_coded, self._witness = ObstacleRepulsionPolicy(self.env), WitnessPolicy(self.env)
            # Only their repulsion term is used (added to the candidate's own eq. 13): the cheap prior will do.
            self._repulsion = {d: ObstacleRepulsionPolicy(self.env, RepulsionConfig(influence=d, prior="eq13"))
                               for d in self.config.repel_distances}  # fmt: skip

    # -- one task ----------------------------------------------------------------------------------------

    def plan(self, seed: int) -> Plan:
        """Search for a successful action sequence for the task of ``reset(seed=seed)``."""
        start = time.perf_counter()
        self._deadline, self._rollouts, self._steps = start + self.config.time_budget, 0, 0
        self._rng = np.random.default_rng(seed)
        obs, _ = self.env.reset(seed=seed)
        assert self.base.task is not None
        self._region, self._root = self.base.task.region, _Rollout([], [self.base.snapshot()], [obs], [])
        best, feasible, reason = self._search()
        success = best.success and self._replay(seed, best.actions)  # deterministic: it must replay
        if best.success and not success:
            reason = f"the plan found ({reason}) does not replay from reset: a bug"
        elif not reason:
            ending = end_reason(best.info, terminated=True)
            reason = f"budget spent; the furthest attempt ({best.steps} steps) ended: {ending}"
        actions = np.array(best.actions, dtype=np.float32).reshape(-1, 7)
        return Plan(seed, success, actions, feasible, reason, self._rollouts, self._steps,
                    time.perf_counter() - start)  # fmt: skip

    def _search(self) -> tuple[_Rollout, bool | None, str]:
        """The best rollout, feasibility and, when known, the reason."""
        config, k = self.config, self.base.task_axes()
        variants = [_Steer(a, gain, project=False) for a, gain in config.variants]
        if self._repulsion:
            a, gain = config.variants[0]
            variants[1:1] = [
                _Steer(a, gain, project=False, witness=True),
                _Steer(a, gain, project=False, hand_coded=True),
            ]
            variants += [_Steer(a, gain, project=False, repel=d) for d in config.repel_distances]
            variants += [_Steer(a, gain, (0.0,) * len(k), c, True, d) for d in config.repel_distances
                         for c in config.swivel_speeds if c]  # fmt: skip
        best = self._run(variants[0])
        if best.success:
            return best, True, variants[0].describe()
        feasible, why = wrist_reach_check(self.base, config.feasibility_cells)
        if feasible is False:
            return best, False, why
        for policy in [*variants[1:], *self._steering(len(k))]:
            if self._spent():
                return best, None, ""
            rollout = self._run(policy)
            if rollout.success:
                return rollout, True, policy.describe()
            best = max(best, rollout, key=_Rollout.score)
        return self._repair(best)

    def _steering(self, k: int) -> list[_Steer]:
        """Stage 2: every corner (or a sample of them) with each swivel speed, the projected form first."""
        corners = list(itertools.product((-1.0, 0.0, 1.0), repeat=k))
        if len(corners) > self.config.max_corners:
            picks = self._rng.choice(len(corners), self.config.max_corners, replace=False)
            corners = [corners[i] for i in sorted(picks)]
        a, gain = self.config.variants[0]
        passes = [(0.0, True), (0.0, False), *((c, True) for c in self.config.swivel_speeds if c != 0.0)]
        return [_Steer(a, gain, corner, c, project) for c, project in passes for corner in corners]

    def _repair(self, best: _Rollout) -> tuple[_Rollout, bool | None, str]:
        """Stage 3: beam over rollouts that switch to a random steering policy before the failure."""
        config, beam, rounds = self.config, [best], 0
        while not self._spent():
            rounds += 1
            candidates = []
            for parent, back in itertools.product(beam, config.backtracks):
                for _ in range(config.repairs_per_backtrack):
                    if self._spent():
                        return best, None, ""
                    policy = self._random_steer()
                    rollout = self._run(policy, parent, max(0, parent.steps - back))
                    if rollout.success:
                        return rollout, True, f"repair round {rounds}: {back} steps back, {policy.describe()}"
                    candidates.append(rollout)
            beam = sorted(candidates, key=_Rollout.score, reverse=True)[: config.beam_width]
            best = max(best, beam[0], key=_Rollout.score)
        return best, None, ""

    def _random_steer(self) -> _Steer:
        rng, k = self._rng, len(self.base.task_axes())
        corner = tuple(float(x) for x in rng.choice([-1.0, 0.0, 1.0], size=k))
        a = float(rng.choice([0.9, 0.7, 0.5, 0.3]))
        swivel = float(rng.choice([0.0, 0.0, 1.0, -1.0, 2.0, -2.0]))
        repel = float(rng.choice(self.config.repel_distances)) if self._repulsion and rng.random() < 0.5 else 0.0
        return _Steer(a, 10.0, corner, swivel, bool(rng.random() < 0.7), repel)

    def _spent(self) -> bool:
        return self._steps >= self.config.step_budget or time.perf_counter() >= self._deadline

    # -- rollouts --------------------------------------------------------------------------------------

    def _run(self, policy: _Steer, parent: _Rollout | None = None, start: int = 0) -> _Rollout:
        """Roll ``policy`` out to the episode's end from ``parent``'s state before step ``start``."""
        parent = parent or self._root
        rollout = _Rollout(parent.actions[:start], parent.snapshots[: start + 1],
                           parent.observations[: start + 1], parent.margins[:start])  # fmt: skip
        self.base.restore(rollout.snapshots[-1])
        self._rollouts += 1
        obs, terminated = rollout.observations[-1], False
        while not terminated and rollout.steps < self.max_steps:
            action = self._action(policy, obs)
            obs, _, terminated, _, info = self.base.step(action)
            self._steps += 1
            rollout.actions.append(action)
            rollout.snapshots.append(self.base.snapshot())
            rollout.observations.append(obs)
            rollout.margins.append(float(info["joint_margin"]))
            rollout.info = info
        rollout.success = bool(terminated and rollout.info.get("is_success", False))
        return rollout

    def _action(self, policy: _Steer, obs: Observation) -> NDArray[np.float32]:
        """``q̇_n / q̇_max`` of ``policy``, scaled (not clipped) into [-1, 1] so that its direction is kept."""
        if policy.witness:
            assert self._witness is not None, "a witness candidate outside the obstacle ids"
            return self._witness.predict(obs)[0]
        if policy.hand_coded:
            assert self._hand_coded is not None, "a hand-coded candidate outside the obstacle ids"
            return self._hand_coded.predict(obs)[0]
        if policy.corner is None:  # eq. 13 from the observation, exactly as agents.policies.baselines computes it
            q = joint_positions(obs, self.lower, self.upper)
            qdot = joint_limit_avoidance(q, self.lower, self.upper, policy.critical_fraction, policy.gain)
            qdot = qdot + self._repelled(policy, np.array(self.base.data.qpos))
            return np.clip(qdot / self.speed, -1.0, 1.0).astype(np.float32)
        q, region = np.array(self.base.data.qpos), self._region
        qdot = joint_limit_avoidance(q, self.lower, self.upper, policy.critical_fraction, policy.gain)
        qdot = qdot + self._repelled(policy, q)
        self.kinematics.update(q)
        frame_t, world = region.frame(float(obs[SLICES["progress"]][0])).T, self.kinematics.jacobian()
        jacobian = np.vstack([frame_t @ world[:3], frame_t @ world[3:]])  # task frame, as the deviations
        pinv = damped_pseudo_inverse(jacobian)
        null = np.eye(7) - pinv @ jacobian
        if policy.project:  # keep eq. 13 off the free axes: they are steered below
            qdot = null @ qdot
        free = region.indices
        if free.size:
            scaled = obs[SLICES["deviation"]].astype(np.float64)
            lower, upper = (obs[SLICES[n]].astype(np.float64)[free] for n in ("bound_lower", "bound_upper"))
            deviation = scaled[free] * np.where(scaled[free] >= 0.0, upper, -lower)
            corner = np.array(policy.corner)
            target = np.where(corner >= 0.0, corner * upper, -corner * lower)
            velocity = np.zeros(6)
            velocity[free] = self.config.target_gain * (target - deviation)
            qdot = qdot + pinv @ velocity
        if policy.swivel:  # along the null vector, signed so that it turns q3 positively
            direction = null[:, 2]
            qdot = qdot + policy.swivel * direction / max(float(np.linalg.norm(direction)), 1e-9)
        action = qdot / self.speed
        return (action / max(1.0, float(np.abs(action).max()))).astype(np.float32)

    def _repelled(self, policy: _Steer, q: FloatArray) -> FloatArray:
        """The obstacle repulsion ``policy`` adds at ``q`` [rad/s] (7,), zero without one."""
        return self._repulsion[policy.repel].repulsion(q) if policy.repel else np.zeros(7)

    def _replay(self, seed: int, actions: list[NDArray[np.float32]]) -> bool:
        """Replay ``actions`` from ``reset(seed=seed)`` through the wrapped env: does it succeed?"""
        self.env.reset(seed=seed)
        info: dict[str, Any] = {}
        for action in actions:
            _, _, terminated, truncated, info = self.env.step(action)
            if terminated or truncated:
                break
        return bool(info.get("is_success", False))
