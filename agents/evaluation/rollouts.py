"""Episode rollouts of any policy with stable-baselines3's ``predict`` signature, and their metrics.

Imports neither torch nor rerun, so evaluation workers and tests can use it without either.

Metrics of one episode (:class:`Episode`), as ``scripts/evaluate.py`` and ``scripts/train.py`` report them:

* ``success``: ``info["is_success"]`` of the last step (False when the episode was truncated); a summary
  gives its rate with the 95 % Wilson interval (``success_ci_low``, ``success_ci_high``).
* ``joint_margin``: the mean over the episode's steps of ``info["joint_margin"]`` (the normalised distance
  of the joint nearest to its limit: 1 at mid-range, 0 at a limit); ``min_joint_margin`` is the smallest
  single-step value.
* ``max_bound_usage``: the largest ``info["bound_usage"]`` (deviation / bound in the free axes; 1 at a bound).
* ``violations``: steps with a path-bound cost (``info["cost"] > 0``, or ``info["bound_cost"]`` on the obstacle ids,
  whose cost also counts a collision): a deviation outside its bound or tracking tolerance.
* ``final_position_error`` [m], ``final_orientation_error`` [rad]: pose of the last step against the goal
  (the target at the path's end), so an aborted episode reports how far it stopped short.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Final, Protocol

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from agents.common.outcomes import bound_cost, end_reason
from agents.evaluation.statistics import wilson_interval
from bfr_gym.envs.observation import joint_positions
from bfr_gym.envs.obstacle_line import ObstacleLineEnv
from bfr_gym.envs.obstacles import Obstacle

if TYPE_CHECKING:  # imported where it runs: the planner itself uses this module
    from agents.policies.planner import SearchPlanner

FloatArray = NDArray[np.float64]


class Policy(Protocol):
    """Anything with stable-baselines3's ``predict``: PPO models and :mod:`agents.policies.baselines` alike."""

    def predict(
        self,
        observation: NDArray[np.float32],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Any, Any]: ...


@dataclass(frozen=True)
class EpisodeTrajectory:
    """One row per observation (reset and every step): what :func:`bfr_gym.recording.log_trajectory` reads.

    Attributes: time [s] (N,); q [rad] (N, 7); deviation, bound_lower, bound_upper, task frame [m, rad]
    (N, 6); tcp_position, target_position, world [m] (N, 3).
    """

    time: FloatArray
    q: FloatArray
    deviation: FloatArray
    bound_lower: FloatArray
    bound_upper: FloatArray
    tcp_position: FloatArray
    target_position: FloatArray
    #: On the obstacle ids: the arm's and the nearest obstacle's nearest points ``(from, to)`` [m] (N, 6), NaN
    #: beyond the detection distance (:func:`bfr_gym.obstacle_recording.log_obstacles` draws them); else None.
    clearance: FloatArray | None = None


@dataclass(frozen=True)
class Episode:
    """Outcome and metrics of one episode (see the module docstring for the definitions)."""

    seed: int
    success: bool
    end_reason: str
    steps: int
    episode_return: float
    joint_margin: float
    min_joint_margin: float
    max_bound_usage: float
    violations: int
    final_position_error: float
    final_orientation_error: float
    free_axes: tuple[str, ...]
    #: Path start and end, world [m], (2, 3).
    path_points: FloatArray
    #: Task frame (world from task), (3, 3).
    task_frame: FloatArray
    #: Per step: ``info["joint_margin"]``, (steps,).
    margins: FloatArray
    trajectory: EpisodeTrajectory | None = None
    #: The search planner's verdict on the task (False: no policy can succeed); None for other policies.
    feasible: bool | None = None
    #: The episode's obstacles (the obstacle ids; empty elsewhere).
    obstacles: tuple[Obstacle, ...] = ()


def _quaternion_angle(a: FloatArray, b: FloatArray) -> float:
    """Rotation angle between unit quaternions ``a`` and ``b`` (w, x, y, z) [rad]."""
    dot = min(1.0, abs(float(np.dot(a, b)) / float(np.linalg.norm(a) * np.linalg.norm(b))))
    return float(2.0 * np.arccos(dot))


def run_episode(env: gym.Env[Any, Any], policy: Policy, seed: int, record: bool = False) -> Episode:
    """Run ``policy`` (deterministic) on ``env`` from ``reset(seed=seed)`` until the episode ends.

    Args:
        env: A ``bfr_gym`` environment (from ``gymnasium.make``, so that the time limit applies).
        policy: Anything with ``predict(observation, deterministic=True)``.
        seed: Seed of the task.
        record: Keep the per-step arrays for :func:`bfr_gym.recording.log_trajectory`.
    """
    base = env.unwrapped
    lower, upper = base.kinematics.position_limits()  # type: ignore[attr-defined]
    obs, info = env.reset(seed=seed)
    task = base.task  # type: ignore[attr-defined]
    timing = task.timing
    path_points = np.array([timing.path.position(0.0), timing.path.position(1.0)])
    _, goal_position, goal_quaternion, _ = timing.target(timing.duration)
    rows: list[tuple[NDArray[np.float32], dict[str, Any]]] = [(obs, info)]
    world = base.world if isinstance(base, ObstacleLineEnv) else None
    clearance = [_clearance_segment(world, base.data)] if record and world is not None else []  # type: ignore[attr-defined]
    total, terminated, truncated = 0.0, False, False
    while not (terminated or truncated):
        action, _ = policy.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32))
        total += float(reward)
        rows.append((obs, info))
        if clearance:
            clearance.append(_clearance_segment(world, base.data))  # type: ignore[attr-defined]
    steps = [i for _, i in rows[1:]]
    margins = np.array([i["joint_margin"] for i in steps], dtype=float)
    last = steps[-1]
    trajectory = None
    if record:
        infos = [i for _, i in rows]
        trajectory = EpisodeTrajectory(
            time=np.array([i["time"] for i in infos], dtype=float),
            q=joint_positions(np.array([o for o, _ in rows]), lower, upper),
            deviation=np.array([i["deviation"] for i in infos], dtype=float),
            bound_lower=np.array([i["bound_lower"] for i in infos], dtype=float),
            bound_upper=np.array([i["bound_upper"] for i in infos], dtype=float),
            tcp_position=np.array([i["ee_pos"] for i in infos], dtype=float),
            target_position=np.array([i["target_pos"] for i in infos], dtype=float),
            clearance=np.array(clearance) if clearance else None,
        )
    return Episode(
        seed=seed,
        success=bool(last.get("is_success", False)),
        end_reason=end_reason(last, terminated),
        steps=len(steps),
        episode_return=total,
        joint_margin=float(margins.mean()),
        min_joint_margin=float(margins.min()),
        max_bound_usage=float(max(i["bound_usage"] for i in steps)),
        violations=sum(1 for i in steps if bound_cost(i) > 0.0),
        final_position_error=float(np.linalg.norm(np.asarray(last["ee_pos"]) - goal_position)),
        final_orientation_error=_quaternion_angle(np.asarray(last["ee_quat"]), np.asarray(goal_quaternion)),
        free_axes=tuple(base.task_axes()),  # type: ignore[attr-defined]
        path_points=path_points,
        task_frame=np.array(task.region.frame(0.0), dtype=float),
        margins=margins,
        trajectory=trajectory,
        obstacles=world.obstacles if world is not None else (),
    )


def _clearance_segment(world: Any, data: Any) -> FloatArray:
    """The arm's and the nearest obstacle's nearest points (6,) [m] (``world.nearest``), NaN beyond detection."""
    segment = world.nearest(data)[1]
    return np.full(6, np.nan) if segment is None else segment


def summarise(episodes: Sequence[Episode]) -> dict[str, float | int]:
    """The per-policy entry of ``evaluate.py``'s ``summary.json`` (definitions in the module docstring)."""
    if not episodes:
        raise ValueError("no episodes to summarise")
    interval = wilson_interval(sum(e.success for e in episodes), len(episodes))
    return {
        "success_rate": float(np.mean([e.success for e in episodes])),
        "success_ci_low": interval.low,
        "success_ci_high": interval.high,
        "mean_joint_margin": float(np.mean([e.joint_margin for e in episodes])),
        "min_joint_margin": float(min(e.min_joint_margin for e in episodes)),
        "max_bound_usage": float(max(e.max_bound_usage for e in episodes)),
        "violations": int(sum(e.violations for e in episodes)),
        "mean_final_position_error": float(np.mean([e.final_position_error for e in episodes])),
        "mean_final_orientation_error": float(np.mean([e.final_orientation_error for e in episodes])),
        "mean_return": float(np.mean([e.episode_return for e in episodes])),
    }


# -- evaluating several policies on the same tasks, optionally in worker processes ------------------------

#: Names of the policies ``scripts/evaluate.py`` compares, in report order; ``lookahead`` is the model-based
#: policy of :mod:`agents.policies.lookahead` (eq. 13 plus anticipation along the known path, not learned);
#: ``repulsion`` the obstacle ids' closest-point repulsion on eq. 13 (:mod:`agents.policies.obstacle_avoidance`);
#: ``witness`` follows the obstacle sampler's certificate (:mod:`agents.policies.witness`, privileged, not a policy);
#: ``search`` is the planner of :mod:`agents.policies.planner`, an upper-bound reference that sees the simulator,
#: not a policy.
POLICY_NAMES: Final = ("zero", "baseline", "lookahead", "repulsion", "ppo", "witness", "search")
#: The policies that exist only on the obstacle ids.
OBSTACLE_POLICIES: Final = ("repulsion", "witness")
#: What ``scripts/evaluate.py`` runs unless told otherwise.
DEFAULT_POLICIES: Final = ("zero", "baseline", "lookahead", "ppo")


@dataclass(frozen=True)
class EvaluationSetup:
    """What every worker needs: the env and the learned policy's file (``None``: no learned policy)."""

    env_id: str
    env_kwargs: dict[str, Any]
    model_path: str | None


@dataclass(frozen=True)
class Job:
    """One episode: a policy name from :data:`POLICY_NAMES`, a task seed, whether to keep the trajectory."""

    policy: str
    seed: int
    record: bool


class Evaluator:
    """An env and the policies on it; :meth:`run` plays one :class:`Job`."""

    def __init__(self, setup: EvaluationSetup) -> None:
        import bfr_gym  # noqa: F401  (worker processes register the ids themselves)
        from agents.policies.baselines import JointLimitAvoidancePolicy, ZeroPolicy
        from agents.policies.lookahead import LookaheadPolicy

        self.env = gym.make(setup.env_id, **setup.env_kwargs)
        self.policies: dict[str, Policy] = {
            "zero": ZeroPolicy(),
            "baseline": JointLimitAvoidancePolicy.for_env(self.env),
            "lookahead": LookaheadPolicy(self.env),
        }
        if isinstance(self.env.unwrapped, ObstacleLineEnv):
            from agents.policies.obstacle_avoidance import ObstacleRepulsionPolicy
            from agents.policies.witness import WitnessPolicy

            self.policies["repulsion"] = ObstacleRepulsionPolicy(self.env)
            self.policies["witness"] = WitnessPolicy(self.env)
        if setup.model_path is not None:
            from stable_baselines3 import PPO  # torch only where a learned policy runs

            from agents.policies.learned import learned_policy

            self.policies["ppo"] = learned_policy(self.env, PPO.load(setup.model_path, device="cpu"))

        self._setup = setup
        self._planner: SearchPlanner | None = None  # made for the first search job

    def run(self, job: Job) -> tuple[Job, Episode]:
        if job.policy != "search":
            return job, run_episode(self.env, self.policies[job.policy], job.seed, record=job.record)
        from agents.policies.planner import SearchPlanner
        from agents.policies.plans import ReplayPolicy

        if self._planner is None:
            self._planner = SearchPlanner(self._setup.env_id, self._setup.env_kwargs)
        plan = self._planner.plan(job.seed)  # on its own env; the replay below is the episode reported
        episode = run_episode(self.env, ReplayPolicy(plan.actions), job.seed, record=job.record)
        return job, dataclasses.replace(episode, feasible=plan.feasible)


_WORKER: Evaluator | None = None


def _init_worker(setup: EvaluationSetup) -> None:
    global _WORKER
    import signal

    import torch

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C goes to the main process, which stops the pool
    torch.set_num_threads(1)
    _WORKER = Evaluator(setup)


def _run_job(job: Job) -> tuple[Job, Episode]:
    assert _WORKER is not None, "worker not initialised"
    return _WORKER.run(job)


def run_jobs(setup: EvaluationSetup, jobs: Sequence[Job], workers: int) -> Iterator[tuple[Job, Episode]]:
    """Play ``jobs``, yielding each result as it completes (in order); ``workers`` > 1 uses a process pool."""
    if workers <= 1:
        evaluator = Evaluator(setup)
        try:
            for job in jobs:
                yield evaluator.run(job)
        finally:
            evaluator.env.close()
        return
    context = multiprocessing.get_context("forkserver")
    with context.Pool(workers, initializer=_init_worker, initargs=(setup,)) as pool:
        yield from pool.imap(_run_job, jobs, chunksize=1)
