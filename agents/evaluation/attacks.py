"""Adversarial checks of the environments' guarantee: attackers that try to break it, each episode judged by
:class:`agents.evaluation.judge.Judge`.

A ``bound_stop`` (the env stops the arm instead of breaking a bound) is a failure, not a violation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Final, Protocol

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from agents.common.outcomes import bound_cost
from agents.evaluation.judge import Judge, Judgement

FloatArray = NDArray[np.float64]
ATTACKER_NAMES: Final = ("bang_bang", "constant", "alternating", "uniform", "greedy")
#: Violation records kept per summary (all are counted).
MAX_RECORDS: Final = 20


class Attacker(Protocol):
    """Chooses the next action (7,) in [-1, 1] for the env's running episode; one instance per episode."""

    def __call__(self, env: gym.Env[Any, Any], judge: Judge) -> FloatArray: ...


def _corner(rng: np.random.Generator) -> FloatArray:
    return rng.choice(np.array([-1.0, 1.0]), size=7)


@dataclass
class Greedy:
    """Among the previous action and ``candidates - 1`` random corners of [-1, 1]^7, the action whose next
    state the judge scores worst (guaranteed-pose ``normalised``; on the dynamic plant plus the speed or
    position ratio): each is tried from :meth:`~BoundedRedundancyEnv.snapshot` and rolled back."""

    rng: np.random.Generator
    candidates: int = 6
    previous: FloatArray = field(default_factory=lambda: np.zeros(7))

    def __call__(self, env: gym.Env[Any, Any], judge: Judge) -> FloatArray:
        base = judge.env
        kinematic = np.array_equal(base.plant.command_configuration(), base.data.qpos)
        options = [self.previous, *(_corner(self.rng) for _ in range(self.candidates - 1))]
        scores = []
        for action in options:
            snapshot = base.snapshot()
            base.step(action.astype(np.float32))  # the bare env: the TimeLimit wrapper must not count tries
            j = judge.judge()
            scores.append(j.normalised + (0.0 if kinematic else max(j.speed_ratio, j.position_ratio)))
            base.restore(snapshot)
        self.previous = options[int(np.argmax(scores))]
        return self.previous


def make_attacker(name: str, rng: np.random.Generator, candidates: int = 6) -> Attacker:
    """A fresh attacker ``name`` (one of :data:`ATTACKER_NAMES`) drawing from ``rng``."""
    if name == "bang_bang":
        return lambda env, judge: _corner(rng)
    if name == "constant":
        held = _corner(rng)
        return lambda env, judge: held
    if name == "alternating":
        sign = [_corner(rng)]

        def alternate(env: gym.Env[Any, Any], judge: Judge) -> FloatArray:
            sign[0] = -sign[0]
            return sign[0]

        return alternate
    if name == "uniform":
        return lambda env, judge: rng.uniform(-1.0, 1.0, size=7)
    if name == "greedy":
        return Greedy(rng, candidates)
    raise ValueError(f"unknown attacker {name!r}; known are {ATTACKER_NAMES}")


@dataclass
class Summary:
    """N episodes of one attacker on one env id, plant and kwargs. ``worst_*`` as in :class:`Judgement`;
    ``info_mismatch``: largest difference between the judge's and ``info["deviation"]`` [m, rad]."""

    env_id: str
    plant: str
    attacker: str
    env_kwargs: list[dict[str, Any]]
    episodes: int = 0
    steps: int = 0
    worst_free_excess: float = -np.inf
    worst_tracked_excess: float = -np.inf
    worst_measured_free_excess: float = -np.inf
    worst_measured_tracked_excess: float = -np.inf
    worst_speed_ratio: float = 0.0
    worst_displacement_ratio: float = 0.0
    worst_position_excess: float = -np.inf
    worst_normalised: float = 0.0
    info_mismatch: float = 0.0
    violations: int = 0
    violating_episodes: int = 0
    cost_steps: int = 0
    bound_stops: int = 0
    joint_limits: int = 0
    collisions: int = 0
    truncations: int = 0
    successes: int = 0
    records: list[dict[str, Any]] = field(default_factory=list)

    def add(self, j: Judgement) -> None:
        self.worst_free_excess = max(self.worst_free_excess, j.free_excess)
        self.worst_tracked_excess = max(self.worst_tracked_excess, j.tracked_excess)
        self.worst_measured_free_excess = max(self.worst_measured_free_excess, j.measured_free_excess)
        self.worst_measured_tracked_excess = max(self.worst_measured_tracked_excess, j.measured_tracked_excess)
        self.worst_speed_ratio = max(self.worst_speed_ratio, j.speed_ratio)
        self.worst_displacement_ratio = max(self.worst_displacement_ratio, j.displacement_ratio)
        self.worst_position_excess = max(self.worst_position_excess, j.position_excess)
        self.worst_normalised = max(self.worst_normalised, j.normalised)


def episode_rng(seed: int, attacker: str) -> np.random.Generator:
    """The attacker's generator for the episode reset with ``seed``: the episode reproduces from these two."""
    return np.random.default_rng([seed, ATTACKER_NAMES.index(attacker)])


def run_attack(
    env_id: str,
    attacker: str,
    seeds: list[int],
    plant: str = "kinematic",
    env_kwargs: Callable[[int], dict[str, Any]] | None = None,
    candidates: int = 6,
    on_episode: Callable[[], None] | None = None,
) -> Summary:
    """One episode of ``attacker`` per seed (``reset(seed=seed)``) on ``env_id``; ``env_kwargs(seed)`` gives
    the kwargs of that episode's env (besides ``plant``)."""
    kwargs_of = env_kwargs or (lambda seed: {})
    summary = Summary(env_id, plant, attacker, [])
    envs: dict[str, tuple[gym.Env[Any, Any], Judge]] = {}
    for seed in seeds:
        kwargs = {**kwargs_of(seed), "plant": plant}
        key = repr(sorted(kwargs.items()))
        if key not in envs:
            env = gym.make(env_id, **kwargs)
            envs[key] = (env, Judge(env))
            summary.env_kwargs.append(kwargs)
        env, judge = envs[key]
        act = make_attacker(attacker, episode_rng(seed, attacker), candidates)
        env.reset(seed=seed)
        step, bad, done = 0, False, False
        previous: tuple[FloatArray, float] | None = None
        while True:
            j = judge.judge(previous)
            previous = np.array(judge.env.data.qpos), judge.env._time
            summary.add(j)
            kinds = j.violations()
            if kinds:
                summary.violations += 1
                bad = True
                if len(summary.records) < MAX_RECORDS:
                    summary.records.append(
                        dict(
                            env_id=env_id,
                            env_kwargs=kwargs,
                            attacker=attacker,
                            seed=seed,
                            step=step,
                            kinds=list(kinds),
                            time=judge.env._time,
                            free_excess=j.free_excess,
                            tracked_excess=j.tracked_excess,
                            speed_ratio=j.speed_ratio,
                            displacement_ratio=j.displacement_ratio,
                            position_excess=j.position_excess,
                            deviation=j.deviation.tolist(),
                            q=judge.env.data.qpos.tolist(),
                        )
                    )
            if done:
                break
            _, _, terminated, truncated, info = env.step(act(env, judge).astype(np.float32))
            step += 1
            summary.steps += 1
            mismatch = float(np.abs(judge.deviation()[0] - info["deviation"]).max())
            summary.info_mismatch = max(summary.info_mismatch, mismatch)
            summary.cost_steps += bound_cost(info) > 0
            done = terminated or truncated
            if done:
                summary.bound_stops += bool(info["bound_stop"])
                summary.joint_limits += info["joint_limit_reached"] >= 0
                summary.collisions += bool(info["collision"])
                summary.truncations += bool(truncated and not terminated)
                summary.successes += bool(info["is_success"])
        summary.episodes += 1
        summary.violating_episodes += bad
        if on_episode is not None:
            on_episode()
    for env, _ in envs.values():
        env.close()
    return summary
