"""Attack the environments' guarantee with adversarial null-space actions and judge every step independently.

For each env id and attacker (:mod:`agents.evaluation.attacks`): ``--episodes`` episodes on the kinematic plant and
``--dynamic-episodes`` on the dynamic plant. The judge checks after the reset and after every agent step that

* every free-axis deviation lies within its bounds and every non-free one within ``tracking_tolerance``
  (1e-5 allowed), for the pose the controller guarantees (the dynamic plant's commanded pose; its measured
  pose lags by the servo error and is reported, not judged);
* joint speeds stay within the velocity limits and positions within the position limits, and the joints'
  actual motion since the previous agent step is no faster than the limits (``|dq| <= limit * dt``).

A ``bound_stop`` (the env stops the arm instead of leaving a bound) is a failure, not a violation.

Writes ``--out``/summary.json and ``--out``/attack.md; exit status 1 if any violation was found (each is
printed with the command that replays its episode), 0 otherwise, 2 for bad arguments.

    .venv/bin/python scripts/attack.py --out runs/attack
    .venv/bin/python scripts/attack.py --ids bfr_gym/RandomLine-v3 --attackers greedy --episodes 100
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
from tqdm import tqdm  # type: ignore[import-untyped]

import bfr_gym
from agents.common import seeds
from agents.common.files import remove_stale_temporaries, write_json, write_text
from agents.evaluation.attacks import ATTACKER_NAMES, Summary, run_attack
from bfr_gym.errors import BfrGymError

LINE_TRACKING = "bfr_gym/LineTracking-v2"


@dataclass(frozen=True)
class Config:
    """Every option of the run, read top to bottom; ``--help`` lists them with these defaults."""

    out: Path = Path("runs/attack")  # folder for summary.json and attack.md
    ids: tuple[str, ...] = bfr_gym.ENV_IDS  # env ids to attack
    attackers: tuple[str, ...] = ATTACKER_NAMES  # attackers to run (agents/evaluation/attacks.py)
    episodes: int = 32  # kinematic-plant episodes per (id, attacker); 0 skips the kinematic plant
    dynamic_episodes: int = 3  # dynamic-plant episodes per (id, attacker); 0 skips it (it steps ~20x slower)
    seed: int = 0  # kinematic episode k resets with seed + k (training range of agents/common/seeds.py)
    dynamic_seed: int | None = None  # dynamic episode k resets with this + k; default seed + episodes
    candidates: int = 6  # greedy: actions tried per step (the previous one and random corners of [-1, 1]^7)
    line_free_axes: tuple[str, ...] = ("ry", "full", "none")  # LineTracking's free_axes, seed % len picks one
    action_rate: float = 25.0  # agent rate [Hz]; max_episode_steps scales with it (500: judge every control step)
    env_kwargs: str = "{}"  # further gymnasium.make kwargs for every env, as a JSON object
    progress: bool = True  # show a progress bar


HELP = {
    "out": "folder for summary.json and attack.md",
    "ids": "env ids to attack",
    "attackers": "attackers: bang_bang (random +-1 per joint every step), constant (one random +-1 vector held), "
    "alternating (a random +-1 vector whose sign flips every step), uniform (uniform in [-1, 1]), greedy (per step "
    "the candidate whose next state the judge scores worst, tried by snapshot/restore)",
    "episodes": "kinematic-plant episodes per (id, attacker); 0 skips the kinematic plant",
    "dynamic_episodes": "dynamic-plant episodes per (id, attacker); 0 skips it (it steps ~20x slower)",
    "seed": f"kinematic episode k resets with seed + k; must lie in the training range [0, {seeds.TRAIN_SEED_END:,})",
    "dynamic_seed": "dynamic episode k resets with this + k (default: seed + episodes); training range too",
    "candidates": "greedy: actions tried per step (the previous action and random corners of [-1, 1]^7)",
    "line_free_axes": "LineTracking-v2's free_axes kwarg; the episode with seed s uses entry s %% len",
    "action_rate": "agent rate [Hz], a divisor of 500 (the control rate); max_episode_steps scales with it; 500 lets "
    "the judge see every control step",
    "env_kwargs": "further gymnasium.make kwargs for every env as a JSON object, e.g. '{\"tracking_tolerance\": 1e-4}'",
    "progress": "show a progress bar (--no-progress hides it)",
}


def parse_args(argv: Sequence[str] | None) -> Config:
    parser = argparse.ArgumentParser(
        prog="attack.py",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
        epilog="The attacker's randomness is np.random.default_rng([seed, attacker index]) per episode, so one "
        "episode replays from its id, plant, kwargs, attacker and seed alone: a violation prints that command. "
        "Exit status: 1 if any violation was found, 0 otherwise, 2 for bad arguments.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    for f in dataclasses.fields(Config):
        flag, default = "--" + f.name.replace("_", "-"), f.default
        if isinstance(default, bool):
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=default, help=HELP[f.name])
        elif isinstance(default, tuple):
            choices = bfr_gym.ENV_IDS if f.name == "ids" else ATTACKER_NAMES if f.name == "attackers" else None
            parser.add_argument(flag, nargs="+", default=list(default), choices=choices, help=HELP[f.name])
        else:
            kind = {
                "out": Path,
                "seed": int,
                "dynamic_seed": int,
                "episodes": int,
                "dynamic_episodes": int,
                "candidates": int,
                "action_rate": float,
                "env_kwargs": str,
            }[f.name]
            parser.add_argument(flag, type=kind, default=default, help=HELP[f.name])
    values = vars(parser.parse_args(argv))
    config = Config(**cast(dict[str, Any], {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}))
    try:
        extra = json.loads(config.env_kwargs)
    except json.JSONDecodeError as exc:
        parser.error(f"--env-kwargs must be a JSON object: {exc}")
    if not isinstance(extra, dict) or {"plant", "action_rate", "free_axes"} & set(extra):
        parser.error("--env-kwargs must be a JSON object without plant, action_rate or free_axes (own options)")
    if config.candidates < 1 or config.episodes < 0 or config.dynamic_episodes < 0:
        parser.error("--candidates must be >= 1 and --episodes, --dynamic-episodes >= 0")
    try:
        seeds.check_training_seed(config.seed, config.episodes)
        seeds.check_training_seed(dynamic_start(config), config.dynamic_episodes)
    except BfrGymError as exc:
        parser.error(str(exc))
    return config


def dynamic_start(config: Config) -> int:
    return config.seed + config.episodes if config.dynamic_seed is None else config.dynamic_seed


def env_kwargs(config: Config, env_id: str, seed: int) -> dict[str, Any]:
    """gymnasium.make kwargs (besides plant) of the episode reset with ``seed``."""
    kwargs: dict[str, Any] = json.loads(config.env_kwargs)
    if config.action_rate != 25.0:
        spec = gym.spec(env_id)
        kwargs.update(
            action_rate=config.action_rate,
            max_episode_steps=round((spec.max_episode_steps or 0) * config.action_rate / 25.0),
        )
    if env_id == LINE_TRACKING:
        kwargs["free_axes"] = config.line_free_axes[seed % len(config.line_free_axes)]
    return kwargs


def replay_command(config: Config, record: dict[str, Any], plant: str) -> str:
    """The command line that replays the episode of one violation record."""
    seed = record["seed"]
    parts = [
        "scripts/attack.py",
        "--ids",
        record["env_id"],
        "--attackers",
        record["attacker"],
        "--line-free-axes",
        str(record["env_kwargs"].get("free_axes", "ry")),
        "--action-rate",
        str(config.action_rate),
        "--env-kwargs",
        f"'{config.env_kwargs}'",
        "--candidates",
        str(config.candidates),
        "--out",
        str(config.out / "replay"),
    ]
    if plant == "kinematic":
        parts += ["--seed", str(seed), "--episodes", "1", "--dynamic-episodes", "0"]
    else:
        parts += ["--episodes", "0", "--dynamic-seed", str(seed), "--dynamic-episodes", "1"]
    return ".venv/bin/python " + " ".join(parts)


def finite(value: Any) -> Any:
    """``value`` with every non-finite float as None (JSON has no infinities)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite(v) for v in value]
    return value


def table(results: list[Summary]) -> str:
    """The markdown table of attack.md."""

    def g(value: float) -> str:
        return "–" if not math.isfinite(value) else f"{value:.3g}"

    rows = [
        "| id | plant | attacker | episodes | steps | worst free excess | worst non-free excess | worst normalised "
        "| max speed / limit | max displacement / (limit dt) | worst position excess [rad] "
        "| measured free / non-free excess | violations | bound stops | joint limits | successes |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for s in results:
        measured = f"{g(s.worst_measured_free_excess)} / {g(s.worst_measured_tracked_excess)}"
        measured = "=" if s.plant == "kinematic" else measured
        rows.append(
            f"| {s.env_id.removeprefix('bfr_gym/')} | {s.plant} | {s.attacker} | {s.episodes} | {s.steps} "
            f"| {g(s.worst_free_excess)} | {g(s.worst_tracked_excess)} | {g(s.worst_normalised)} "
            f"| {s.worst_speed_ratio:.9f} | {s.worst_displacement_ratio:.9f} "
            f"| {g(s.worst_position_excess)} | {measured} | **{s.violations}** | {s.bound_stops} | {s.joint_limits} "
            f"| {s.successes} |"
        )
    return "\n".join(rows) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    config = parse_args(argv)
    started = time.perf_counter()
    plans = [
        (plant, env_id, attacker, [start + k for k in range(count)])
        for plant, start, count in (
            ("kinematic", config.seed, config.episodes),
            ("dynamic", dynamic_start(config), config.dynamic_episodes),
        )
        if count
        for env_id in config.ids
        for attacker in config.attackers
    ]
    results: list[Summary] = []
    with tqdm(total=sum(len(p[3]) for p in plans), disable=not config.progress, unit="episode") as bar:
        for plant, env_id, attacker, episode_seeds in plans:
            bar.set_description(f"{plant} {env_id.removeprefix('bfr_gym/')} {attacker}")
            kwargs = functools.partial(env_kwargs, config, env_id)
            results.append(run_attack(env_id, attacker, episode_seeds, plant, kwargs, config.candidates, bar.update))
    wall = time.perf_counter() - started
    violations = [dict(r, plant=s.plant, replay=replay_command(config, r, s.plant)) for s in results for r in s.records]
    config.out.mkdir(parents=True, exist_ok=True)
    for leftover in remove_stale_temporaries(config.out):
        print(leftover, flush=True)
    write_json(
        config.out / "summary.json",
        finite(
            {
                "config": {k: str(v) if isinstance(v, Path) else v for k, v in dataclasses.asdict(config).items()},
                "wall_s": wall,
                "episodes": sum(s.episodes for s in results),
                "steps": sum(s.steps for s in results),
                "violations": sum(s.violations for s in results),
                "results": [dataclasses.asdict(s) for s in results],
                "violation_records": violations,
            }
        ),
    )
    header = (
        f"# Attack on the guarantee\n\n{sum(s.episodes for s in results)} episodes, {sum(s.steps for s in results)} "
        f"agent steps, {wall:.0f} s. Excesses are how far a deviation lies outside its bound (free axes) or "
        "tracking tolerance (non-free axes) [m or rad], negative inside; 1e-5 is allowed. Normalised: deviation / "
        "(bound or tolerance + 1e-5), > 1 a violation. The dynamic plant is judged on its commanded pose; its "
        "measured pose (lagging by the servo error) is reported only.\n\n"
    )
    write_text(config.out / "attack.md", header + table(results))
    print(table(results))
    print(f"{sum(s.episodes for s in results)} episodes in {wall:.1f} s; results in {config.out}")
    for s in results:
        if s.violations:
            print(
                f"{s.violations} violating steps in {s.violating_episodes} episodes of {s.plant} {s.env_id} "
                f"{s.attacker}; the first {min(3, len(s.records))} below, {len(s.records)} in summary.json"
            )
        for record in s.records[:3]:
            v = dict(record, plant=s.plant)
            print(
                f"VIOLATION {v['kinds']} {v['env_id']} {v['plant']} {v['attacker']} seed {v['seed']} "
                f"step {v['step']} (t = {v['time']:.3f} s): free excess {v['free_excess']:.3g}, "
                f"non-free excess {v['tracked_excess']:.3g}, speed ratio {v['speed_ratio']:.9f}, "
                f"displacement ratio {v['displacement_ratio']:.9f}, position excess {v['position_excess']:.3g}"
                f"\n  replay: {replay_command(config, v, s.plant)}"
            )
    return 1 if any(s.violations for s in results) else 0


if __name__ == "__main__":
    sys.exit(main())
