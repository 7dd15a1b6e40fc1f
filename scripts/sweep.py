"""Sweep PPO hyper-parameters over several training seeds with Ray Tune: every trial is one ``scripts/train.py``
run; the configuration with the best mean validation success is then evaluated on held-out tasks.

Local Ray on this machine by default (``ray.init`` with its cores, nothing to start by hand); ``--address``
joins a running Ray cluster. Outputs in ``--out``:

* ``runs/config<i>_seed<s>/``: each trial's train.py folder (``model.zip``, ``best_model.zip``, ``train.rrd``,
  ``summary.json``, checkpoints).
* ``sweep.md``: per configuration the validation success mean with its 95 % interval over seeds (Student's
  t), the best configuration, and its held-out evaluation (``held_out/seed<s>/``: scripts/evaluate.py).
* ``summary.json``: the same, machine-readable; ``sweep.json``: the space and settings, checked on ``--resume``.
* ``tune/``: Ray Tune's experiment state (``--resume`` restores it: finished trials are not run again); each
  trial's ``result.json`` also names the Ray node it ran on (``node_id``).

Ctrl-C (or SIGTERM) stops the sweep: finished trials are kept, running ones save their checkpoint and stop;
``sweep.md`` shows what finished; the same command with ``--resume`` continues (exit status 130 until then).

    .venv/bin/python scripts/sweep.py --out runs/sweep --grid '{"learning_rate": [1e-4, 3e-4]}' --seeds 0,10
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

# Ray reads this once, on import: set here, before it, or Ray folds the trials' similar progress lines into one.
os.environ.setdefault("RAY_DEDUP_LOGS", "0")

import gymnasium as gym
import ray
from ray import tune

from agents.common import cli
from agents.common import seeds as seed_ranges
from agents.common.files import write_json, write_text
from agents.sweep.ray_workers import SETUP_HOOK
from agents.sweep.search import (
    ConfigResult,
    Space,
    TrialResult,
    best_config,
    group,
    held_out_mean,
    held_out_row,
    make_space,
    read_space_file,
    read_trial,
    sweep_markdown,
    trial_name,
)
from agents.sweep.trial import Progress, TrainTrial, directory_name, result_of, thread_limits
from agents.training.envs import runs_native
from agents.training.ppo_config import PPOConfig, describe_config
from bfr_gym.errors import BfrGymError

SCRIPTS: Final = Path(__file__).resolve().parent
INTERRUPTED_STATUS: Final = 130
#: Settings that must match between a sweep and its --resume.
RESUMED_SETTINGS: Final = ("space", "env", "env_kwargs", "timesteps", "n_envs", "eval_every", "eval_episodes")


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="sweep.py",
        description=(
            "Run scripts/train.py for every combination of PPOConfig values (--grid) and every training seed "
            "(--seeds) as Ray Tune trials, then write sweep.md and summary.json to --out: per configuration the "
            "validation success mean with its 95 % interval over seeds, the best configuration and its evaluation "
            "on held-out tasks. Local Ray with this machine's cores unless --address names a cluster. Needs the sweep "
            "extra: pip install -c requirements.lock -e '.[sweep]'."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=(
            "PPOConfig fields for --grid (agents/training/ppo.py; defaults shown):\n"
            + describe_config(PPOConfig())
            + "\n\nSeeds: training seeds below "
            f"{seed_ranges.TRAIN_SEED_END:,} (env i of seed s gets s + i, so seeds must lie --n-envs apart); the "
            f"choice uses the validation tasks (from {seed_ranges.VALIDATION_SEED_START:,}) only; the held-out tasks "
            f"(from {seed_ranges.TEST_SEED_START:,}) evaluate the chosen configuration and nothing else.\n"
            'A space file (--space) is JSON or YAML: {"grid": {"learning_rate": [0.0001, 0.0003]}, "seeds": [0, 10]}.\n'
            "On a cluster: `ray start --head` on one machine, `ray start --address HEAD:6379` on the others, every "
            "machine with this checkout installed at the same path and --out on a file system they share; then run "
            "this with --address HEAD:6379. A head that finds a token (~/.ray/auth_token, which any local Ray run "
            "writes) turns Ray's token authentication on: then the other machines' `ray start` and this script need "
            "RAY_AUTH_MODE=token and the same token (that file, or RAY_AUTH_TOKEN).\n"
            "Exit status: 0 when every trial finished, 130 after Ctrl-C/SIGTERM (--resume continues), 1 when a "
            "trial failed, 2 for bad arguments."
        ),
    )
    parser.add_argument(
        "--out", type=Path, default=Path("runs/sweep"), metavar="DIR", help="output folder (default: %(default)s)"
    )
    parser.add_argument(
        "--grid", default=None, metavar="JSON",
        help='PPOConfig field -> list of values, as a JSON object; every combination is one configuration, e.g. '
        '\'{"learning_rate": [1e-4, 3e-4], "n_steps": [2048]}\' (default: {}, the PPOConfig defaults only)',
    )  # fmt: skip
    parser.add_argument(
        "--seeds", default=None, metavar="LIST", help="comma-separated training seeds, each configuration runs all "
        "(default: 0,10,20)"
    )  # fmt: skip
    parser.add_argument("--space", type=Path, default=None, metavar="FILE", help="a JSON/YAML file with 'grid' and/or "
                        "'seeds' instead of --grid/--seeds")  # fmt: skip
    cli.add_env_arguments(parser)
    parser.add_argument(
        "--timesteps", type=int, default=100_000, metavar="N", help="training steps per trial (default: %(default)s)"
    )
    parser.add_argument(
        "--n-envs", type=int, default=1, metavar="N", help="train.py's --n-envs per trial (default: %(default)s)"
    )  # fmt: skip
    parser.add_argument(
        "--eval-every", type=int, default=50_000, metavar="N", help="validation evaluation every N steps of a trial; "
        "0: only at its end (default: %(default)s)"
    )  # fmt: skip
    parser.add_argument(
        "--eval-episodes",
        type=int,
        default=100,
        metavar="K",
        help="validation tasks per evaluation (default: %(default)s)",
    )
    parser.add_argument(
        "--checkpoint-every",
        type=int,
        default=50_000,
        metavar="N",
        help="train.py's --checkpoint-every (default: %(default)s)",
    )
    parser.add_argument("--device", default="cpu", help="torch device of every trial (default: %(default)s)")
    parser.add_argument(
        "--test-episodes", type=int, default=100, metavar="N", help="held-out tasks for each seed of the best "
        "configuration (scripts/evaluate.py); 0: no held-out evaluation (default: %(default)s)"
    )  # fmt: skip
    parser.add_argument(
        "--cpus-per-trial", type=int, default=None, metavar="C", help="CPUs Ray reserves per trial; torch, BLAS and "
        "numba threads (and the dynamic plant's stepping threads, as many as numba's) are held to it (default: 1 where "
        "train.py steps the envs in its own process, the native vector env of either plant; else --n-envs, a "
        "process each)"
    )  # fmt: skip
    parser.add_argument(
        "--num-cpus", type=int, default=os.cpu_count() or 1, metavar="C", help="CPUs of the local Ray instance "
        "(default: this machine's, %(default)s); ignored with --address"
    )  # fmt: skip
    parser.add_argument(
        "--max-concurrent",
        type=int,
        default=0,
        metavar="K",
        help="trials at once; 0: as many as the CPUs allow (default)",
    )
    parser.add_argument(
        "--address", default=None, help="a running Ray cluster to join (HEAD:6379, or 'auto'); default: local Ray"
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep in --out (Tune's restore): finished trials are not run again",
    )
    args = parser.parse_args(argv)
    args.env_kwargs = cli.env_kwargs(parser, args)
    if args.space is not None and (args.grid is not None or args.seeds is not None):
        parser.error("--space replaces --grid and --seeds: give one or the other")
    if min(args.timesteps, args.n_envs, args.eval_episodes, args.num_cpus) < 1:
        parser.error("--timesteps, --n-envs, --eval-episodes and --num-cpus must be >= 1 (a sweep needs validation)")
    if min(args.eval_every, args.checkpoint_every, args.test_episodes, args.max_concurrent) < 0:
        parser.error("--eval-every, --checkpoint-every, --test-episodes and --max-concurrent must be >= 0")
    if args.cpus_per_trial is None:  # a trial's train.py runs with --vec auto
        args.cpus_per_trial = 1 if runs_native(args.env, args.env_kwargs) else args.n_envs
    if args.cpus_per_trial < 1:
        parser.error("--cpus-per-trial must be >= 1")
    return args


def load_space(args: argparse.Namespace) -> Space:
    if args.space is not None:
        given = read_space_file(args.space)
        return make_space(given.get("grid", {}), given.get("seeds", [0, 10, 20]), args.n_envs)
    try:
        grid = json.loads(args.grid) if args.grid is not None else {}
        seeds = [int(s) for s in (args.seeds or "0,10,20").split(",") if s.strip()]
    except ValueError as exc:
        raise BfrGymError(f"--grid takes a JSON object and --seeds integers like 0,10: {exc}") from exc
    return make_space(grid, seeds, args.n_envs)


def settings_of(args: argparse.Namespace, space: Space) -> dict[str, Any]:
    out = args.out.resolve()
    return {
        "space": space.as_dict(),
        "seeds": list(space.seeds),
        "env": args.env,
        "env_kwargs": args.env_kwargs,
        "timesteps": args.timesteps,
        "n_envs": args.n_envs,
        "eval_every": args.eval_every,
        "eval_episodes": args.eval_episodes,
        "checkpoint_every": args.checkpoint_every,
        "device": args.device,
        "cpus_per_trial": args.cpus_per_trial,
        "runs": str(out / "runs"),
        "train_script": str(SCRIPTS / "train.py"),
    }


def check_out(args: argparse.Namespace, settings: dict[str, Any]) -> str | None:
    """Why ``--out`` cannot take this sweep, or None: an earlier sweep is only continued with ``--resume``, and
    only with the same space and settings."""
    saved = args.out / "sweep.json"
    started = saved.exists() and tune.Tuner.can_restore(str((args.out / "tune").resolve()))
    if not args.resume:
        return f"{args.out} holds a sweep already: --resume continues it, or choose another --out" if started else None
    if not started:
        return f"--resume: {args.out} holds no sweep to continue"
    earlier = json.loads(saved.read_text())
    changed = [
        f"{k}: {earlier.get(k)!r} there, {settings[k]!r} here"
        for k in RESUMED_SETTINGS
        if earlier.get(k) != settings[k]
    ]
    return f"--resume needs the sweep's own settings; changed: {'; '.join(changed)}" if changed else None


def run_sweep(args: argparse.Namespace, space: Space, settings: dict[str, Any]) -> tuple[list[TrialResult], int]:
    """All trials on Ray Tune (restored with --resume): the results of those that finished, and how many failed."""
    specs = [
        {"config": index, "seed": seed, "hyperparams": values}
        for index, values in enumerate(space.configurations())
        for seed in space.seeds
    ]
    trainable = tune.with_resources(tune.with_parameters(TrainTrial, settings=settings), {"cpu": args.cpus_per_trial})
    path = str((args.out / "tune").resolve())
    if args.resume:
        tuner = tune.Tuner.restore(path, trainable, resume_unfinished=True, restart_errored=True)
    else:
        tuner = tune.Tuner(
            trainable,
            param_space={"trial": tune.grid_search(specs)},
            tune_config=tune.TuneConfig(
                max_concurrent_trials=args.max_concurrent or None, trial_dirname_creator=directory_name
            ),
            run_config=tune.RunConfig(
                name="tune",
                storage_path=str(args.out.resolve()),
                failure_config=tune.FailureConfig(max_failures=0),
                checkpoint_config=tune.CheckpointConfig(checkpoint_at_end=False),  # the run folder is the state
                callbacks=[Progress(len(specs))],
                verbose=1,
            ),
        )
    handler = signal.getsignal(signal.SIGINT)
    try:
        grid = tuner.fit()
    finally:
        signal.signal(signal.SIGINT, handler)  # Tune leaves its own, which only sets a flag, behind
    results = [grid[k] for k in range(len(grid))]
    finished = [result_of(result.metrics or {}) if result.error is None else None for result in results]
    return [r for r in finished if r is not None], len(grid.errors)


def held_out(args: argparse.Namespace, best: ConfigResult) -> list[dict[str, Any]]:
    """scripts/evaluate.py on each seed's best_model.zip of the chosen configuration (eq. 13 beside the first)."""
    rows = []
    workers = 1 if args.test_episodes < 20 else min(2, args.num_cpus)  # a pool costs more than a few tasks take
    for k, trial in enumerate(best.trials):
        out = args.out / "held_out" / f"seed{trial.seed}"
        model = Path(trial.run) / "best_model.zip"
        command = [
            sys.executable, str(SCRIPTS / "evaluate.py"), "--model", str(model), "--out", str(out),
            "--policies", "baseline,ppo" if k == 0 else "ppo", "--episodes", str(args.test_episodes),
            "--env", args.env, "--env-kwargs", json.dumps(args.env_kwargs), "--record", "1",
            "--workers", str(workers),
        ]  # fmt: skip
        print(
            f"[sweep] held-out evaluation of {trial_name(best.index, trial.seed)}: {args.test_episodes} tasks",
            flush=True,
        )
        completed = subprocess.run(command, capture_output=True, text=True, env=dict(os.environ, **thread_limits(2)))
        if completed.returncode != 0:
            raise BfrGymError(
                f"scripts/evaluate.py failed for {model}:\n{completed.stdout[-2000:]}{completed.stderr[-2000:]}"
            )
        rows.append(held_out_row(json.loads((out / "summary.json").read_text()), trial.seed, str(model)))
    return rows


def report(args: argparse.Namespace, settings: dict[str, Any], configs: list[ConfigResult],
           best: ConfigResult | None, rows: list[dict[str, Any]], wall: float) -> None:  # fmt: skip
    markdown = sweep_markdown(settings, configs, best, rows)
    write_text(args.out / "sweep.md", markdown)
    write_json(
        args.out / "summary.json",
        {
            "settings": settings,
            "configurations": [c.as_dict() for c in configs],
            "best_config": None if best is None else best.index,
            "best_hyperparams": None if best is None else best.hyperparams,
            "held_out": rows,
            "held_out_over_seeds": held_out_mean(rows),
            "wall_time_s": round(wall, 3),
        },
    )
    print("\n" + markdown, flush=True)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    start = time.perf_counter()
    try:
        space = load_space(args)
        settings = settings_of(args, space)
        problem = check_out(args, settings)
        if problem is not None:
            raise BfrGymError(problem)
        env = gym.make(args.env, **args.env_kwargs)  # bad kwargs fail here; one step compiles numba's cache
        env.reset(seed=seed_ranges.VALIDATION_SEED_START)
        env.step(env.action_space.sample())
        env.close()
    except (BfrGymError, TypeError, ValueError) as exc:
        print(f"sweep.py: error: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.resume:
        write_json(args.out / "sweep.json", settings)
    total = len(space.configurations()) * len(space.seeds)
    print(
        f"sweep: {total} trials ({len(space.configurations())} configuration(s) × {len(space.seeds)} seed(s)) into "
        f"{args.out}",
        flush=True,
    )
    interrupted, errors = False, 0
    try:
        ray.init(
            address=args.address,
            num_cpus=None if args.address else args.num_cpus,
            include_dashboard=False,
            runtime_env={"worker_process_setup_hook": SETUP_HOOK},  # the ids are registered in every worker
        )
        # SIGTERM (a scheduler's stop) does what Ctrl-C does: Tune's handler stops the trials and saves its
        # state. Set after ray.init, whose own handler would abort the process.
        signal.signal(signal.SIGTERM, lambda signum, frame: signal.raise_signal(signal.SIGINT))
        results, errors = run_sweep(args, space, settings)
        configs = group(space, results)
        best = best_config(configs)
        finished = len(results) == total
        rows = held_out(args, best) if finished and best is not None and args.test_episodes else []
    except (KeyboardInterrupt, BfrGymError) as exc:  # Tune takes Ctrl-C during the trials; this came after them
        if isinstance(exc, BfrGymError):
            print(f"sweep.py: error: {exc}", file=sys.stderr)
            errors += 1
        interrupted, rows = True, []
        results = read_runs(space, settings)
        configs = group(space, results)
        best, finished = best_config(configs), len(results) == total
    finally:
        ray.shutdown()
    report(args, settings, configs, best if finished else None, rows, time.perf_counter() - start)
    if finished and not interrupted:
        return 0
    print(
        f"sweep: {len(results)} of {total} trials finished{f', {errors} failed' if errors else ''}"
        "; the same command with --resume continues",
        flush=True,
    )
    return 1 if errors else INTERRUPTED_STATUS


def read_runs(space: Space, settings: dict[str, Any]) -> list[TrialResult]:
    """The trials whose run folders hold a complete summary."""
    found = []
    for index, _ in enumerate(space.configurations()):
        for seed in space.seeds:
            with contextlib.suppress(BfrGymError):  # not finished
                found.append(read_trial(Path(settings["runs"]) / trial_name(index, seed), index, seed))
    return found


if __name__ == "__main__":
    raise SystemExit(main())
