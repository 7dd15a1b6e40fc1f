"""Which training tasks a hand-coded policy fails: the pool that residual training oversamples.

Under the lookahead policy about 96 % of RandomLine-v3 tasks succeed, so uniformly drawn training episodes
carry almost no signal about the tasks that matter (an episode's outcome is its main reward). Screening a
range of *training* seeds once (agents/common/seeds.py: never validation or held-out ones) and replaying the
failures more often lets PPO see them a few times per rollout.

    python -m agents.training.screening --start 0 --count 18000 --out agents/policies/lookahead_failures.json
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Final

import gymnasium as gym
import numpy as np

from agents.common import cli, seeds
from agents.common.outcomes import end_reason
from agents.policies.lookahead import LookaheadBatch
from bfr_gym.envs.vector import NativeVectorEnv
from bfr_gym.errors import ConfigurationError

PROG: Final = "python -m agents.training.screening"


def screen(
    env_id: str,
    task_seeds: Sequence[int],
    num_envs: int = 64,
    progress: Callable[[int, int], None] | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> dict[int, str]:
    """Run the lookahead policy on each seed of ``env_id`` made with ``env_kwargs``; return
    ``{seed: end reason}`` of the episodes it fails (``progress(tasks done, failures so far)`` after each batch).

    The episodes run ``num_envs`` at a time on the native vector env, the lookahead of all of them in one
    compiled call (:class:`agents.policies.lookahead.LookaheadBatch`): sub-env ``k`` reset with seed ``s`` is
    ``gymnasium.make(env_id, **env_kwargs)`` reset with ``s``, so each outcome is
    :func:`agents.evaluation.rollouts.run_episode`'s.
    """
    for seed in task_seeds:
        if not 0 <= seed < seeds.TRAIN_SEED_END:
            raise ConfigurationError(f"screening uses training seeds only (below {seeds.TRAIN_SEED_END}), got {seed}")
    failures: dict[int, str] = {}
    if not task_seeds:
        return failures
    n = min(num_envs, len(task_seeds))
    envs = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **(env_kwargs or {}))
    native = envs.unwrapped
    assert isinstance(native, NativeVectorEnv), f"{env_id}'s vector entry point is not bfr_gym's"
    lookahead = LookaheadBatch(native.envs[0])
    try:
        for first in range(0, len(task_seeds), n):
            chunk = list(task_seeds[first : first + n])
            padded: list[int | None] = [*chunk, *[chunk[-1]] * (n - len(chunk))]  # spare sub-envs repeat a task
            obs, _ = native.reset(seed=padded)
            running = np.arange(n) < len(chunk)
            while running.any():
                # An ended sub-env starts another task on the next step (autoreset); its results are not read.
                actions = lookahead.analyse(obs, native.tasks).action  # type: ignore[arg-type]  # all reset
                obs, _, terminated, truncated, infos = native.step(actions)
                for k in np.flatnonzero(running & (terminated | truncated)):
                    info = {
                        key: infos[key][k] for key in ("is_success", "joint_limit_reached", "bound_stop", "collision")
                    }
                    if not info["is_success"]:
                        failures[chunk[k]] = end_reason(info, bool(terminated[k]))
                running &= ~(terminated | truncated)
            if progress is not None:
                progress(first + len(chunk), len(failures))
    finally:
        envs.close()
    return failures


def load_seed_pool(path: Path, env_id: str, env_kwargs: dict[str, Any]) -> list[int]:
    """The failing training seeds in a file written by this module's ``main``, screened on ``env_id`` made
    with ``env_kwargs`` (a pool of another env's tasks would replay unrelated tasks)."""
    data = json.loads(path.read_text())
    pool = [int(s) for s in data["failures"]]
    if not pool or any(not 0 <= s < seeds.TRAIN_SEED_END for s in pool):
        raise ConfigurationError(f"{path}: need a non-empty list of training seeds (below {seeds.TRAIN_SEED_END})")
    if "env_id" not in data:
        raise ConfigurationError(f"{path} does not say which env its tasks are of (no 'env_id'): write it with {PROG}")
    screened_on = (data["env_id"], data.get("env_kwargs", {}))
    if screened_on != (env_id, env_kwargs):
        raise ConfigurationError(
            f"{path} holds tasks of {screened_on[0]} with kwargs {json.dumps(screened_on[1])}, not of {env_id} with "
            f"{json.dumps(env_kwargs)}; screen this env's training tasks ({PROG} --env {env_id} "
            "--env-kwargs ... --out FILE) and pass that FILE, or train without replay (hard_fraction 0)"
        )
    return pool


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    cli.add_env_arguments(parser)
    parser.add_argument("--start", type=int, default=0, help="first training seed (default: %(default)s)")
    parser.add_argument("--count", type=int, default=18000, help="seeds to screen (default: %(default)s)")
    parser.add_argument("--out", type=Path, required=True, help="JSON file to write")
    args = parser.parse_args(argv)
    kwargs = cli.env_kwargs(parser, args)

    begin = time.perf_counter()
    task_seeds = list(range(args.start, args.start + args.count))
    tenths = [0]

    def report(done: int, failed: int) -> None:  # a line at each tenth of the way
        if done * 10 // args.count > tenths[0]:
            tenths[0] = done * 10 // args.count
            print(f"screened {done:,} of {args.count:,} tasks, {failed} failed ({time.perf_counter() - begin:.0f} s)")

    failures = screen(args.env, task_seeds, progress=report, env_kwargs=kwargs)
    record = {
        "env_id": args.env,
        "env_kwargs": kwargs,
        "policy": "agents.policies.lookahead.LookaheadPolicy()",
        "screened": [args.start, args.start + args.count],
        "failures": sorted(failures),
        "end_reasons": {str(s): r for s, r in sorted(failures.items())},
        "wall_time_s": round(time.perf_counter() - begin, 1),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record) + "\n")
    print(f"{len(failures)} of {args.count} tasks failed; wrote {args.out} ({record['wall_time_s']} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
