"""Measure how closely the dynamic plant's measured TCP keeps the task (agents/evaluation/tracking.py).

Runs a policy on the dynamic plant: the paper's line (``LineTracking``, ``free_axes`` ``ry`` and ``full``) on every
shipped robot, then ``--tasks`` held-out ``RandomLine`` tasks, and reports per case the agent steps with ``cost``
1, the largest measured non-free deviations (m, rad) and free-bound excesses, and whether the independent judge
agrees with ``cost`` at every agent step. ``--policy bang_bang`` is the alternating-corners attack.

    .venv/bin/python scripts/track.py --out runs/track                         # eq. 13, 100 held-out tasks
    .venv/bin/python scripts/track.py --feedback measured --out runs/track_measured
    .venv/bin/python scripts/track.py --mass-scale 0.8 1.2 --servo-gain-scale 0.8 1.2 --out runs/track_uncertain

writes ``summary.json`` (the settings, one record per episode, the totals per case) to ``--out`` and prints a
Markdown table.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym

import bfr_gym  # noqa: F401 (registers the ids)
from agents.common.files import write_json
from agents.common.seeds import DEFAULT_ENV_ID, held_out_seeds
from agents.evaluation.tracking import POLICY_NAMES, TrackingEpisode, track_episode
from bfr_gym.robot.catalog import ROBOT_NAMES

LINE_ID = "bfr_gym/LineTracking-v2"


@dataclass
class Config:
    out: Path = Path("runs/track")
    policy: str = "eq13"
    tasks: int = 100  # held-out RandomLine tasks (seeds from 10,000,000)
    robots: tuple[str, ...] = ROBOT_NAMES  # for the paper's line
    feedback: str = "commanded"
    mass_scale: tuple[float, float] | None = None
    servo_gain_scale: tuple[float, float] | None = None


def parse(argv: Sequence[str] | None) -> Config:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Config.out, help="output folder (default: %(default)s)")
    parser.add_argument("--policy", choices=POLICY_NAMES, default=Config.policy, help="default: %(default)s")
    parser.add_argument("--tasks", type=int, default=Config.tasks, help="held-out RandomLine tasks (default: 100)")
    parser.add_argument(
        "--robots", nargs="+", choices=ROBOT_NAMES, default=ROBOT_NAMES,
        help="robots for the paper's line (default: all)",
    )  # fmt: skip
    parser.add_argument(
        "--feedback", choices=("commanded", "measured"), default=Config.feedback,
        help="what the controller works on: the commanded joints (default) or the measured ones",
    )  # fmt: skip
    for name in ("mass-scale", "servo-gain-scale"):
        parser.add_argument(
            f"--{name}", type=float, nargs=2, metavar=("LOW", "HIGH"),
            help=f"per-episode {name.replace('-', ' ')} factors drawn in [LOW, HIGH] (default: off)",
        )  # fmt: skip
    args = parser.parse_args(argv)
    if args.tasks < 0:
        parser.error("--tasks must be >= 0")
    scales = {k: None if v is None else (v[0], v[1]) for k, v in (("m", args.mass_scale), ("s", args.servo_gain_scale))}
    return Config(args.out, args.policy, args.tasks, tuple(args.robots), args.feedback, scales["m"], scales["s"])


def totals(episodes: Sequence[TrackingEpisode]) -> dict[str, Any]:
    steps = sum(e.steps for e in episodes)
    costs = sum(e.cost_steps for e in episodes)
    return {
        "episodes": len(episodes),
        "successes": sum(e.success for e in episodes),
        "steps": steps,
        "cost_steps": costs,
        "clean_fraction": (steps - costs) / steps if steps else float("nan"),
        "judged_steps": sum(e.judged_steps for e in episodes),
        "missed_by_cost": sum(e.missed_by_cost for e in episodes),
        "between_agent_steps": sum(e.between_agent_steps for e in episodes),
        "worst_position_error_m": max(e.worst_position_error for e in episodes),
        "worst_rotation_error_rad": max(e.worst_rotation_error for e in episodes),
        "worst_free_excess": max(e.worst_free_excess for e in episodes),
    }


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    config = parse(argv)
    kwargs: dict[str, Any] = {"plant": "dynamic", "feedback": config.feedback}
    for name, scale in (("mass_scale", config.mass_scale), ("servo_gain_scale", config.servo_gain_scale)):
        if scale is not None:
            kwargs[name] = scale
    cases: list[tuple[str, str, dict[str, Any], list[int]]] = [
        (f"{LINE_ID} {robot} {axes}", LINE_ID, {"robot": robot, "free_axes": axes}, [0])
        for robot in config.robots
        for axes in ("ry", "full")
    ]
    if config.tasks:
        cases.append((f"{DEFAULT_ENV_ID} lwr4plus", DEFAULT_ENV_ID, {}, held_out_seeds(config.tasks)))
    started, records, summary = time.monotonic(), [], {}
    print("| case | successes | agent steps with cost | largest non-free error (mm, mrad) | largest free excess |")
    print("|---|---:|---:|---:|---:|")
    for name, env_id, case_kwargs, seeds in cases:
        env = gym.make(env_id, **kwargs, **case_kwargs)
        episodes = []
        for k, seed in enumerate(seeds):
            episodes.append(track_episode(env, env_id, seed, config.policy))
            if len(seeds) > 1 and (k + 1) % 10 == 0:
                print(f"  {name}: {k + 1}/{len(seeds)} tasks", file=sys.stderr, flush=True)
        env.close()
        summary[name] = total = totals(episodes)
        records += [{"case": name, **dataclasses.asdict(e)} for e in episodes]
        print(
            f"| {name} | {total['successes']}/{total['episodes']} | {total['cost_steps']} of {total['steps']} "
            f"| {1e3 * total['worst_position_error_m']:.3f}, {1e3 * total['worst_rotation_error_rad']:.3f} "
            f"| {total['worst_free_excess']:.2e} |", flush=True,
        )  # fmt: skip
    result = {
        "settings": {**dataclasses.asdict(config), "out": str(config.out), "env_kwargs": kwargs},
        "cases": summary,
        "episodes": records,
        "wall_time_s": time.monotonic() - started,
    }
    config.out.mkdir(parents=True, exist_ok=True)
    write_json(config.out / "summary.json", result)
    missed = sum(t["missed_by_cost"] for t in summary.values())
    print(f"judged excursions without cost: {missed} (must be 0); wall time {result['wall_time_s']:.0f} s")
    return result


if __name__ == "__main__":
    main()
