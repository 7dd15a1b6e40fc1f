"""Distil the privileged witness tracker into an observation-only policy by DAgger (bfr_gym/ObstacleLine-v3).

The teacher (agents/policies/witness.py) reads the task's known collision-free joint path, so it is no policy;
the student sees only the observation and learns a residual on the hand-coded obstacle repulsion
(agents/policies/obstacle_avoidance.py) from the teacher's actions on the states it visits itself. How, and
every setting: agents/training/distill.py. Outputs in ``--out``:

* ``best_model.zip``: the student of the iteration with the most validation successes, a PPO archive that
  ``scripts/evaluate.py --env bfr_gym/ObstacleLine-v3 --policies repulsion,ppo --model`` plays (as a repulsion
  residual, its settings in ``bfr_config``); ``model_iter<i>.zip`` after each iteration.
* ``progress.json``: the settings and per iteration: beta, samples, fit loss, training success, the validation
  outcome of every task and its paired comparison with the repulsion and the witness on the same tasks.
* ``reference.json``: the repulsion's and witness's validation outcomes (reused by ``--reference``).

    .venv/bin/python scripts/distill.py --out runs/distill_a   # the defaults (the best on validation), ~20 min
    .venv/bin/python scripts/distill.py --seed 1 --out runs/distill_b --reference runs/distill_a/reference.json
    .venv/bin/python scripts/distill.py --out runs/distill_c --no-hard-only --residual-scale 1 --teacher-gain 2

What the runs gave on validation: docs/obstacles.md ("Learning from the witness").
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import torch

import bfr_gym  # noqa: F401  (registers the ids)
from agents.common import seeds
from agents.common.files import write_json
from agents.training.distill import DistillConfig, distill, reference_outcomes
from bfr_gym.errors import BfrGymError


def parse_args(argv: Sequence[str] | None) -> tuple[DistillConfig, argparse.Namespace]:
    """The run's :class:`DistillConfig` (one option per field, its help from the field) and the other options."""
    parser = argparse.ArgumentParser(
        prog="distill.py",
        description=(
            "DAgger: play training tasks with a beta-mixture of the privileged witness teacher and the student, "
            "label every visited state with the teacher's action, keep all data, fit the student (an SB3 PPO "
            "actor's mean, a residual on the obstacle repulsion) by mean squared error, validate; repeat."
        ),
        epilog=(
            f"Training tasks lie below {seeds.TRAIN_SEED_END:,}; validation uses the first --validation-episodes "
            f"seeds from {seeds.VALIDATION_SEED_START:,}; held-out seeds ({seeds.TEST_SEED_START:,} on) are never "
            "played here: evaluate the chosen best_model.zip with scripts/evaluate.py. torch runs on one thread."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    for field in dataclasses.fields(DistillConfig):
        flag = "--" + field.name.replace("_", "-")
        default = field.default
        if isinstance(default, bool):
            parser.add_argument(
                flag, action=argparse.BooleanOptionalAction, default=default, help=field.metadata["help"]
            )
        elif isinstance(default, tuple):
            parser.add_argument(flag, type=int, nargs="+", default=list(default), help=field.metadata["help"])
        else:
            parser.add_argument(flag, type=type(default), default=default, help=field.metadata["help"])
    parser.add_argument("--out", type=Path, required=True, help="output folder (created; files replaced)")
    parser.add_argument(
        "--reference",
        type=Path,
        default=None,
        help="reference.json of an earlier run on the same validation seeds (default: play the repulsion and the "
        "witness here first, about 40 s for 200 tasks)",
    )
    args = parser.parse_args(argv)
    values = {f.name: getattr(args, f.name) for f in dataclasses.fields(DistillConfig)}
    values["net_arch"] = tuple(values["net_arch"])
    try:
        config = DistillConfig(**values)
    except BfrGymError as exc:
        parser.error(str(exc))
    return config, args


def main(argv: Sequence[str] | None = None) -> int:
    config, args = parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    val_seeds = seeds.validation_seeds(config.validation_episodes)
    if args.reference is not None:
        reference = json.loads(args.reference.read_text())
        if any([t["seed"] for t in tasks] != val_seeds for tasks in reference.values()):
            print(f"distill.py: error: {args.reference} is not on these validation seeds", file=sys.stderr)
            return 2
    else:
        env = gym.make(config.env_id)
        reference = reference_outcomes(env, val_seeds, config.teacher_repulsion, config.teacher_gain)
        env.close()
    write_json(out / "reference.json", reference)
    print(", ".join(f"{k} {sum(t['success'] for t in v)}/{len(v)}" for k, v in reference.items()) + " on validation")
    progress = distill(config, out, reference)
    print(
        f"best: iteration {progress['best_iteration']} with {progress['best_validation_successes']}/"
        f"{len(val_seeds)} validation successes; {out / 'best_model.zip'}; {progress['wall_time_s']:.0f} s"
    )
    return 0


if __name__ == "__main__":
    torch.set_num_threads(1)  # the fits are small: one thread leaves the other core to another job
    raise SystemExit(main())
