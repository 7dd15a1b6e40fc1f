"""RandomLine's tasks per seed, flattened, to pin what a seed gives (``python -m tests.task_record`` records
``tests/data/random_line_tasks.npz`` from the reference code; ``tests/envs/test_random_line.py`` replays it)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Final

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import bfr_gym  # noqa: F401 (registers the ids)
from bfr_gym.control.region import AXIS_NAMES

PATH: Final = Path(__file__).parent / "data" / "random_line_tasks.npz"
#: Seeds recorded.
SEEDS: Final = range(120)


def task_row(env: gym.Env[Any, Any]) -> NDArray[np.float64]:
    """The current task as one row: start, end, quat, speed, free mask, caps (padded with 0), q0 (24 + 6 + 6)."""
    task: Any = env.unwrapped.task  # type: ignore[attr-defined]
    path, region = task.timing.path, task.region
    caps = np.zeros(6)
    if region.axes:
        caps[: len(region.axes)] = region.schedule.upper_cap
    free = np.array([a in region.axes for a in AXIS_NAMES], dtype=float)
    return np.concatenate([path.start, path.end, path.quat, [task.timing.speed], free, caps, task.q0])


def record() -> dict[str, NDArray[np.float64]]:
    """Tasks of :data:`SEEDS` from fresh resets, and of the consecutive resets after seed 0 (the stream carries on)."""
    env = gym.make("bfr_gym/RandomLine-v3")
    seeded, following = [], []
    for seed in SEEDS:
        env.reset(seed=seed)
        seeded.append(task_row(env))
    for _ in range(40):
        env.reset()
        following.append(task_row(env))
    env.close()
    return {"seeded": np.array(seeded), "following": np.array(following)}


if __name__ == "__main__":
    np.savez_compressed(PATH, **record())  # type: ignore[arg-type]
    print(f"{PATH}: {PATH.stat().st_size / 1e3:.0f} kB")
