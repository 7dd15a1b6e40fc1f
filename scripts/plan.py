"""Run the search planner (agents/policies/planner.py) on many RandomLine tasks in worker processes.

The planner sees the simulator: its success rate is an upper-bound reference for policies, not a policy's.

    .venv/bin/python scripts/plan.py --split test --count 500 --workers 2 --out runs/plan

writes ``summary.json`` (success rate, infeasible tasks, failed seeds, wall time) and ``plans.jsonl`` (one
line per task) to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import time
from collections.abc import Iterator, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from agents.common.files import remove_stale_temporaries, write_json
from agents.common.seeds import DEFAULT_ENV_ID, TEST_SEED_START, TRAIN_SEED_END, VALIDATION_SEED_START
from agents.policies.planner import SearchPlanner
from agents.policies.plans import Plan, PlannerConfig

SPLITS = {"train": 0, "validation": VALIDATION_SEED_START, "test": TEST_SEED_START}
_PLANNER: SearchPlanner | None = None


def _init(env_id: str, config: PlannerConfig, worker: bool = True) -> None:
    global _PLANNER
    import signal

    import bfr_gym  # noqa: F401  (the worker registers the ids itself)

    if worker:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C goes to the main process, which stops the pool
    _PLANNER = SearchPlanner(env_id, config=config)


def _plan(seed: int) -> Plan:
    assert _PLANNER is not None, "worker not initialised"
    return _PLANNER.plan(seed)


def plan_all(env_id: str, config: PlannerConfig, seeds: Sequence[int], workers: int) -> Iterator[Plan]:
    """Plans for ``seeds``, in order; ``workers`` > 1 uses a forkserver process pool."""
    if workers <= 1:
        _init(env_id, config, worker=False)
        yield from map(_plan, seeds)
        return
    context = multiprocessing.get_context("forkserver")
    with context.Pool(workers, initializer=_init, initargs=(env_id, config)) as pool:
        yield from pool.imap(_plan, seeds, chunksize=1)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env-id", default=DEFAULT_ENV_ID, help="environment id (default: %(default)s)")
    parser.add_argument(
        "--split",
        choices=tuple(SPLITS),
        default="validation",
        help="seed range (agents/common/seeds.py): train from 0, validation from 5,000,000, test (held-out) from "
        "10,000,000 (default: %(default)s)",
    )
    parser.add_argument("--offset", type=int, default=0, help="first seed's offset into the split (default: 0)")
    parser.add_argument("--count", type=int, default=100, help="tasks (default: %(default)s)")
    parser.add_argument("--seeds", type=int, nargs="*", help="explicit seeds instead of --split/--count")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default: %(default)s)")
    parser.add_argument(
        "--step-budget",
        type=int,
        default=PlannerConfig.step_budget,
        help="env steps per task, all rollouts together (default: %(default)s)",
    )
    parser.add_argument("--out", type=Path, default=Path("runs/plan"), help="output folder (default: %(default)s)")
    args = parser.parse_args(argv)
    seeds = args.seeds or [SPLITS[args.split] + args.offset + k for k in range(args.count)]
    if args.split == "train" and not args.seeds and seeds[-1] >= TRAIN_SEED_END:
        parser.error(f"training seeds end at {TRAIN_SEED_END}")
    config = PlannerConfig(step_budget=args.step_budget)
    args.out.mkdir(parents=True, exist_ok=True)
    for leftover in remove_stale_temporaries(args.out):
        print(leftover, flush=True)
    start, plans = time.perf_counter(), []
    with (args.out / "plans.jsonl").open("w") as file:
        for plan in plan_all(args.env_id, config, seeds, args.workers):
            plans.append(plan)
            row = {k: v for k, v in asdict(plan).items() if k != "actions"} | {"length": len(plan.actions)}
            file.write(json.dumps(row) + "\n")
            file.flush()
            if not plan.success:
                print(f"seed {plan.seed}: {plan.reason} ({plan.seconds:.1f} s)", flush=True)
            if len(plans) % max(1, len(seeds) // 20) == 0:
                rate = sum(p.success for p in plans) / len(plans)
                print(
                    f"[{len(plans):>5}/{len(seeds)}] {time.perf_counter() - start:6.1f} s, success {rate:.3f}",
                    flush=True,
                )
    wall = time.perf_counter() - start
    summary = {
        "env_id": args.env_id,
        "tasks": len(plans),
        "success_rate": sum(p.success for p in plans) / max(len(plans), 1),
        "infeasible": [p.seed for p in plans if p.feasible is False],
        "failed": [p.seed for p in plans if not p.success],
        "wall_seconds": wall,
        "workers": args.workers,
        "task_seconds": sum(p.seconds for p in plans),
        "config": asdict(config),
    }
    write_json(args.out / "summary.json", summary)
    print(json.dumps({k: v for k, v in summary.items() if k != "config"}))
    return summary


if __name__ == "__main__":
    main()
