"""Golden rollouts: what the envs and the case study produce, to 1e-9 (the dynamic-plant runs re-recorded with
LineTracking-v2 and RandomLine-v3, the RandomPath runs with RandomPath-v2, the ObstacleLine runs with
ObstacleLine-v3, the others unchanged since the #13 refactor).

``python -m tests.golden`` (re)records ``tests/data/golden_rollouts.npz``; ``tests/test_golden.py`` replays it.
Record only from a commit whose rollouts are the reference (a change of what a seed and an action sequence
produce bumps the env version instead).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Final

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import bfr_gym  # noqa: F401 (registers the ids)
from bfr_gym import case_study
from bfr_gym.control.equations import joint_limit_avoidance
from bfr_gym.control.rollout import run_kinematic

FloatArray = NDArray[np.float64]
PATH: Final = Path(__file__).parent / "data" / "golden_rollouts.npz"

#: (name, env id, kwargs, seed, action kind, agent steps at most). ``eq13``: eq. (13) from the joint state, as
#: the case study's policy; ``random``: uniform actions from a generator seeded by the run's index.
RUNS: Final[tuple[tuple[str, str, dict[str, Any], int, str, int], ...]] = (
    ("line_ry_eq13", "bfr_gym/LineTracking-v2", {}, 0, "eq13", 250),
    ("line_ry_random", "bfr_gym/LineTracking-v2", {}, 0, "random", 60),
    ("line_full_random", "bfr_gym/LineTracking-v2", {"free_axes": "full"}, 0, "random", 60),
    ("line_none_eq13", "bfr_gym/LineTracking-v2", {"free_axes": "none"}, 0, "eq13", 100),
    ("line_ry_dynamic", "bfr_gym/LineTracking-v2", {"plant": "dynamic"}, 0, "random", 25),
    ("random0_random", "bfr_gym/RandomLine-v3", {}, 0, "random", 40),
    ("random1_eq13", "bfr_gym/RandomLine-v3", {}, 1, "eq13", 60),
    ("random2_random", "bfr_gym/RandomLine-v3", {}, 2, "random", 40),
    ("random5_random", "bfr_gym/RandomLine-v3", {}, 5, "random", 40),
    ("random3_dynamic", "bfr_gym/RandomLine-v3", {"plant": "dynamic"}, 3, "eq13", 20),
    ("path0_arc_eq13", "bfr_gym/RandomPath-v2", {}, 0, "eq13", 60),  # past a task-window re-sample (25 steps)
    ("path5_spline_random", "bfr_gym/RandomPath-v2", {}, 5, "random", 60),
    ("obstacle0_eq13", "bfr_gym/ObstacleLine-v3", {}, 0, "eq13", 120),  # to its collision
    ("obstacle2_random", "bfr_gym/ObstacleLine-v3", {}, 2, "random", 40),
)
#: Numeric info entries recorded per step.
INFO_KEYS: Final = (
    "deviation", "bound_lower", "bound_upper", "tracking_error", "bound_usage", "joint_margin", "cost", "collision",
    "progress", "ee_pos", "ee_quat", "target_pos", "target_quat", "time", "joint_limit_reached", "bound_stop",
    "self_motion_scale", "task_velocity_limited", "is_success",
)  # fmt: skip
#: Case-study rows kept: every this many control steps (and the last).
CASE_STRIDE: Final = 100


def _eq13_action(env: gym.Env[Any, Any]) -> NDArray[np.float32]:
    base: Any = env.unwrapped
    q = np.array(base.data.qpos)
    gain, fraction = case_study.NULL_SPACE_GAIN, case_study.CRITICAL_FRACTION
    qdot_n = joint_limit_avoidance(q, base.lower_limits, base.upper_limits, fraction, gain)
    action: NDArray[np.float32] = np.clip(qdot_n / base.null_space_speed, -1.0, 1.0).astype(np.float32)
    return action


def rollout(index: int) -> dict[str, FloatArray]:
    """Run ``RUNS[index]``: per row (the reset first) observation, reward, flags, info and joint state."""
    _, env_id, kwargs, seed, kind, steps = RUNS[index]
    env = gym.make(env_id, **kwargs)
    rng = np.random.default_rng(1000 + index)
    obs, info = env.reset(seed=seed)
    rows: dict[str, list[Any]] = {"obs": [obs], "reward": [0.0], "terminated": [False], "truncated": [False]}
    rows.update({key: [info[key]] for key in INFO_KEYS})
    rows["reward_terms"] = [[info[k] for k in sorted(info) if k.startswith("reward_")]]
    rows["qpos"], rows["qvel"] = [np.array(env.unwrapped.data.qpos)], [np.array(env.unwrapped.data.qvel)]  # type: ignore[attr-defined]
    for _ in range(steps):
        action = _eq13_action(env) if kind == "eq13" else rng.uniform(-1.0, 1.0, 7).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        for key, value in (("obs", obs), ("reward", reward), ("terminated", terminated), ("truncated", truncated)):
            rows[key].append(value)
        for key in INFO_KEYS:
            rows[key].append(info[key])
        rows["reward_terms"].append([info[k] for k in sorted(info) if k.startswith("reward_")])
        rows["qpos"].append(np.array(env.unwrapped.data.qpos))  # type: ignore[attr-defined]
        rows["qvel"].append(np.array(env.unwrapped.data.qvel))  # type: ignore[attr-defined]
        if terminated or truncated:
            break
    env.close()
    return {key: np.array(values, dtype=np.float32 if key == "obs" else np.float64) for key, values in rows.items()}


def case(scenario: str) -> dict[str, FloatArray]:
    """The case study's rollout (``scripts/reproduce_paper.py``), every ``CASE_STRIDE``-th row and its outcome."""
    setup = case_study.build(scenario)
    result = run_kinematic(setup.controller, setup.q0, setup.policy)
    rows = np.unique(np.append(np.arange(0, result.time.size, CASE_STRIDE), result.time.size - 1))
    outcome = [
        float(result.completed),
        float(result.aborted_joint or 0),
        float("nan") if result.abort_time is None else result.abort_time,
        result.max_violation,
        float(result.task_velocity_limited_steps),
        result.final_position_error,
        result.final_orientation_error,
        float(result.time.size),
    ]
    return {
        "time": result.time[rows],
        "q": result.q[rows],
        "joint_velocity": result.joint_velocity[rows],
        "deviation": result.deviation[rows],
        "bound_lower": result.bound_lower[rows],
        "bound_upper": result.bound_upper[rows],
        "tcp_position": result.tcp_position[rows],
        "outcome": np.array(outcome),
    }


def record_all() -> dict[str, FloatArray]:
    arrays: dict[str, FloatArray] = {}
    for index, (name, *_) in enumerate(RUNS):
        arrays.update({f"{name}/{key}": value for key, value in rollout(index).items()})
    for scenario in case_study.SCENARIOS:
        arrays.update({f"case_{scenario}/{key}": value for key, value in case(scenario).items()})
    return arrays


if __name__ == "__main__":
    PATH.parent.mkdir(exist_ok=True)
    np.savez_compressed(PATH, **record_all())  # type: ignore[arg-type]
    print(f"{PATH}: {PATH.stat().st_size / 1e3:.0f} kB")
