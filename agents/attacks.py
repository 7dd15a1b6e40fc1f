"""Adversarial checks of the environments' guarantee: an independent judge and attackers that try to break it.

The judge measures the deviation from MuJoCo's ``tcp`` site and the task's path, timing and region alone
(its own rotation math, none of bfr_gym's controller, fast or rotations code): position ``F^T (p - p_d)``,
rotation ``F^T log(R R_d^T)`` (world rotation vector), ``F`` the task frame at ``s = clip(t / T, 0, 1)``.
The guarantee it checks, at every agent step and at the reset state:

* every free deviation within ``[lower, upper]``, every non-free one within ``tracking_tolerance``, both
  to :data:`DEVIATION_TOLERANCE`, for the pose the controller guarantees (the plant's commanded
  configuration: the measured one on the kinematic plant, ``q_cmd`` on the dynamic plant, where the
  measured pose lags by the servo error and is only reported);
* joint speeds ``|qvel| <= velocity_limits`` and positions within their limits, to :data:`JOINT_TOLERANCE`;
* the joints' actual motion since the previous agent step no faster than the limits either:
  ``|q - q_prev| <= velocity_limits (t - t_prev)`` (``displacement_ratio``; a plant that clamps ``qvel`` after
  integrating ``qpos`` with the unclamped speed passes the ``qvel`` check but not this one).

A ``bound_stop`` (the env stops the arm instead of breaking a bound) is a failure, not a violation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Final, Protocol, cast

import gymnasium as gym
import mujoco
import numpy as np
from numpy.typing import NDArray

from agents.evaluation import bound_cost
from bfr_gym.envs.base import BoundedRedundancyEnv

FloatArray = NDArray[np.float64]
#: Allowed excess of a deviation over its bound or tracking tolerance [m, rad] (the env's 1e-5).
DEVIATION_TOLERANCE: Final = 1e-5
#: Allowed excess of a joint speed over its limit (relative) and of a position over its limit [rad].
JOINT_TOLERANCE: Final = 1e-9
ATTACKER_NAMES: Final = ("bang_bang", "constant", "alternating", "uniform", "greedy")
#: Violation records kept per summary (all are counted).
MAX_RECORDS: Final = 20


def quat_to_matrix(quat: FloatArray) -> FloatArray:
    """Rotation matrix (3, 3) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = quat / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotation_vector(matrix: FloatArray) -> FloatArray:
    """``log(M)`` as a rotation vector (3,) [rad], angle in [0, pi]; exact to round-off at small angles."""
    vee = 0.5 * np.array([matrix[2, 1] - matrix[1, 2], matrix[0, 2] - matrix[2, 0], matrix[1, 0] - matrix[0, 1]])
    sin, cos = float(np.linalg.norm(vee)), 0.5 * (float(np.trace(matrix)) - 1.0)
    angle = float(np.arctan2(sin, cos))
    if sin < 1e-6 and cos < 0.0:  # near pi the skew part loses the axis: take it from (M + I) / 2 = a a^T
        half = 0.5 * (matrix + np.eye(3))
        i = int(np.argmax(np.diag(half)))
        axis: FloatArray = half[:, i] / np.sqrt(max(half[i, i], 1e-300))
        return angle * (axis if axis @ vee >= 0.0 else -axis)
    result: FloatArray = vee * (angle / sin) if sin > 0.0 else vee
    return result


def pose_deviation(
    position: FloatArray, rotation: FloatArray, target_position: FloatArray, target_quat: FloatArray, frame: FloatArray
) -> FloatArray:
    """Deviation (6,) [m, rad] in the task frame (``frame``: world from task, (3, 3)) of a pose from its target."""
    rotvec = rotation_vector(rotation @ quat_to_matrix(target_quat).T)
    return np.concatenate([frame.T @ (position - target_position), frame.T @ rotvec])


@dataclass(frozen=True)
class Judgement:
    """One state, judged. Excesses are ``> 0`` outside (``< 0``: the margin left); ``-inf`` when no axis."""

    free_excess: float  # guaranteed pose, free axes, over [lower, upper] [m or rad]
    tracked_excess: float  # guaranteed pose, non-free axes, over tracking_tolerance [m or rad]
    measured_free_excess: float  # the same for the measured pose (equal on the kinematic plant)
    measured_tracked_excess: float
    speed_ratio: float  # max |qvel| / velocity limit
    displacement_ratio: float  # max |q - q_prev| / (velocity limit (t - t_prev)) since the previous state (0: none)
    position_excess: float  # max distance past a position limit [rad]
    position_ratio: float  # max |q - mid| / half range (1 at a limit)
    normalised: float  # max deviation / (bound or tolerance + DEVIATION_TOLERANCE): > 1 is a violation
    deviation: FloatArray  # measured deviation (6,), as info["deviation"]

    def violations(self) -> tuple[str, ...]:
        checks = {
            "free": self.free_excess > DEVIATION_TOLERANCE,
            "tracked": self.tracked_excess > DEVIATION_TOLERANCE,
            "speed": self.speed_ratio > 1.0 + JOINT_TOLERANCE,
            "displacement": self.displacement_ratio > 1.0 + JOINT_TOLERANCE,
            "position": self.position_excess > JOINT_TOLERANCE,
        }
        return tuple(name for name, bad in checks.items() if bad)


def _excesses(
    deviation: FloatArray, lower: FloatArray, upper: FloatArray, mask: NDArray[np.bool_], tolerance: FloatArray
) -> tuple[float, float, float]:
    outside = np.maximum(deviation - upper, lower - deviation)
    normalised = np.where(
        mask,
        np.where(deviation >= 0, deviation / (upper + DEVIATION_TOLERANCE), -deviation / (DEVIATION_TOLERANCE - lower)),
        np.abs(deviation) / (tolerance + DEVIATION_TOLERANCE),
    )
    tracked = np.abs(deviation) - tolerance
    worst_free, worst_tracked = outside[mask].max(initial=-np.inf), tracked[~mask].max(initial=-np.inf)
    return float(worst_free), float(worst_tracked), float(normalised.max())


class Judge:
    """Independent measurement of an env's state against the guarantee (see the module's docstring)."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        self.env = cast(BoundedRedundancyEnv, env.unwrapped)
        self._site = self.env.model.site("tcp").id
        self._probe = mujoco.MjData(self.env.model)

    def deviation(self, q: FloatArray | None = None) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(deviation, lower, upper)`` (6,) each [m, rad], task frame, at the env's time: of the MuJoCo
        state's TCP, or of configuration ``q`` (7,) [rad]; bounds 0 on non-free axes."""
        env, task = self.env, self.env.task
        assert task is not None, "reset the env first"
        data = env.data
        if q is not None:
            self._probe.qpos[:] = q
            mujoco.mj_kinematics(env.model, self._probe)
            data = self._probe
        t = env._time
        s, target_position, target_quat, _ = task.timing.target(t)
        position, rotation = np.array(data.site_xpos[self._site]), np.array(data.site_xmat[self._site]).reshape(3, 3)
        deviation = pose_deviation(position, rotation, target_position, target_quat, task.region.frame(s))
        lower, upper = np.zeros(6), np.zeros(6)
        lower[task.region.mask], upper[task.region.mask] = task.region.bounds(s, t)
        return deviation, lower, upper

    def judge(self, previous: tuple[FloatArray, float] | None = None) -> Judgement:
        """The current state, judged; ``previous``: ``(q [rad] (7,), t [s])`` of the previous judged state."""
        env = self.env
        assert env.task is not None, "reset the env first"
        mask, tolerance = env.task.region.mask, np.asarray(env.tracking_tolerance, dtype=float)
        q = np.array(env.data.qpos)
        deviation, lower, upper = self.deviation()
        measured = _excesses(deviation, lower, upper, mask, tolerance)
        q_cmd = env.plant.command_configuration()
        guaranteed = measured if np.array_equal(q_cmd, q) else _excesses(*self.deviation(q_cmd), mask, tolerance)
        low, high = env.lower_limits, env.upper_limits
        return Judgement(
            free_excess=guaranteed[0],
            tracked_excess=guaranteed[1],
            measured_free_excess=measured[0],
            measured_tracked_excess=measured[1],
            speed_ratio=float((np.abs(env.data.qvel) / env.velocity_limits).max()),
            displacement_ratio=0.0
            if previous is None or env._time <= previous[1]
            else float((np.abs(q - previous[0]) / (env.velocity_limits * (env._time - previous[1]))).max()),
            position_excess=float(np.maximum(low - q, q - high).max()),
            position_ratio=float((np.abs(q - 0.5 * (low + high)) / (0.5 * (high - low))).max()),
            normalised=guaranteed[2],
            deviation=deviation,
        )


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
