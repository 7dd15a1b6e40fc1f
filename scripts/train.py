"""Train a null-space policy with PPO (stable-baselines3, torch) on a bfr_gym environment.

The agent outputs the null-space joint velocity; the bounded-functional-redundancy controller keeps the
path deviations inside their bounds whatever it does. Outputs in ``--out``:

* ``model.zip``: the trained policy (``PPO.load``; ``scripts/evaluate.py --model``).
* ``summary.json``: ``env_id``, ``timesteps``, ``wall_time_s``, ``final_eval_success_rate``, ``seed``,
  ``interrupted``, and the settings (``n_envs``, ``env_kwargs``, ``hyperparameters``, ``resumed_from``,
  ``validation``).
* ``train.rrd``: rerun recording of the training curves and of the periodic evaluation rollouts in 3-D
  (entities: :mod:`agents.training.log`). ``rerun train.rrd`` to look at it.
* ``best_model.zip``: the policy at the periodic evaluation with the highest validation success rate (ties:
  the higher mean joint margin); ``summary.json`` says which step (``best_eval``), ``best_model.json`` also on
  which validation tasks. A ``--resume`` run into the same folder replaces it only with a better evaluation on
  the same tasks; one scored on other tasks is kept as ``best_model_until_<steps>.zip`` before the first save.
* ``checkpoints/ppo_<steps>.zip`` every ``--checkpoint-every`` steps.

Ctrl-C (or SIGTERM) saves ``checkpoints/ppo_<steps>_interrupted.zip``, ``model.zip``, ``summary.json`` (``interrupted``
true) and a closed ``train.rrd``, then exits with status 130 (training stops at its next step; a second Ctrl-C stops
at once); ``--resume`` continues from any checkpoint. An error during training saves
``checkpoints/ppo_<steps>_crashed.zip`` and a closed ``train.rrd`` before it propagates.
Every file is written under a temporary name and renamed into place; temporary files left by a run killed
outright are cleared by the next run in the folder (a recording is kept as ``train_unfinished_<pid>.rrd``).

    .venv/bin/python scripts/train.py --out runs/ppo    # the defaults: 2M steps, 16 native envs, ~15 min on 2 cores
"""

from __future__ import annotations

import torch._dynamo  # first: before any mujoco.Renderer exists (docs/facts.md, "Libraries"); also binds `torch`

# isort: split
import argparse
import dataclasses
import json
import os
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import gymnasium as gym
from stable_baselines3 import PPO

from agents.common import cli, seeds
from agents.common.files import remove_stale_temporaries, write_atomically, write_json
from agents.training import best_model
from agents.training.best_model import Score, Validation
from agents.training.callback import TrainingCallback
from agents.training.envs import close_vec_env, make_vec_env, validation_env
from agents.training.log import TrainingRecorder, about_text
from agents.training.ppo import config_of, load_policy, make_model, with_stdout_logger
from agents.training.ppo_config import TRAINING_REWARD_FIELDS, PPOConfig, describe_config
from agents.training.sb3_vec import NativeVecEnv
from agents.training.stop_request import StopRequest
from bfr_gym.errors import BfrGymError

APP_ID: Final = "bfr_gym_train"
#: Training tasks the lookahead policy fails (agents.training.screening), replayed by the 'lookahead' residual policy.
HARD_SEEDS: Final = Path(__file__).resolve().parents[1] / "agents" / "policies" / "lookahead_failures.json"
#: Exit status after Ctrl-C (128 + SIGINT), as shells report it.
INTERRUPTED_STATUS: Final = 130
#: ``--vec`` choices.
VEC_KINDS: Final = ("auto", "native", "subproc")


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="train.py",
        description=(
            "Train a PPO policy (stable-baselines3, torch) that chooses the null-space joint velocity of the KUKA "
            "LWR4+ while the bounded-functional-redundancy controller keeps the path deviations inside their bounds. "
            "Writes model.zip, summary.json, train.rrd (rerun: training curves, evaluation rollouts in 3-D) and "
            "checkpoints/ into --out. Ctrl-C (or SIGTERM) saves a checkpoint, model.zip and a closed train.rrd (exit "
            "status 130)."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=(
            "PPO hyper-parameters (agents/training/ppo_config.py: PPOConfig; override with --hyperparams):\n"
            + describe_config(PPOConfig())
            + f"\n\nSeeds: training envs use --seed + i (below {seeds.TRAIN_SEED_END:,}); the periodic evaluation "
            f"uses the fixed validation seeds from {seeds.VALIDATION_SEED_START:,}; scripts/evaluate.py's held-out "
            f"tasks start at {seeds.TEST_SEED_START:,} (agents/common/seeds.py).\n"
            "Evaluation metrics: success rate (info['is_success'] at the episode's end) and mean joint margin (per "
            "episode, the mean over its steps of info['joint_margin']: 1 at mid-range, 0 at a limit).\n"
            "Exit status: 0 on completion, 130 after Ctrl-C, 2 for bad arguments."
        ),
    )
    cli.add_env_arguments(parser)
    parser.add_argument(
        "--n-envs",
        type=int,
        default=16,
        metavar="N",
        help="parallel environments, run as --vec says (default: %(default)s)",
    )
    parser.add_argument(
        "--vec",
        choices=VEC_KINDS,
        default="auto",
        help="how the N envs run: 'native' all in this process (agents/training/sb3_vec.py; the kinematic plant in one "
        "compiled call, the lookahead policy's lookahead too; the dynamic plant on a thread per core), 'subproc' one "
        "process each (SubprocVecEnv; DummyVecEnv for 1); 'auto' native on an id with a native vector env, the "
        "faster (docs/results/speed.md) (default: %(default)s)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of PPO and of the training envs (env i gets seed + i); with --resume, seeds the resumed envs "
        "(default: %(default)s)",
    )
    parser.add_argument(
        "--timesteps",
        type=int,
        default=2_000_000,
        metavar="N",
        help="total environment steps (all envs together) to train to; with --resume the count continues from the "
        "checkpoint's, so training stops at N in all (SB3 rounds up to whole rollouts) (default: %(default)s)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("runs/ppo"),
        metavar="DIR",
        help="output directory, created if missing; model.zip, summary.json and train.rrd there are replaced (on "
        "--resume an existing train.rrd is kept as train_until_<steps>.rrd) (default: %(default)s)",
    )
    parser.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="CHECKPOINT.zip",
        help="continue training this model (a checkpoint or model.zip) with its hyper-parameters; the step count "
        "continues (reset_num_timesteps=False); --out's best_model.zip is replaced only by a better evaluation on the "
        "same validation tasks (one scored on other tasks is first kept as best_model_until_<steps>.zip)",
    )
    parser.add_argument(
        "--hyperparams",
        type=json.loads,
        default={},
        metavar="JSON",
        help="PPOConfig fields to override, as a JSON object, e.g. '{\"n_steps\": 512}' (see below; with --resume "
        "only the training-reward fields margin_reward, failure_reward and cost_penalty)",
    )
    parser.add_argument(
        "--eval-every",
        type=int,
        default=250_000,
        metavar="N",
        help="evaluate the deterministic policy on the validation tasks after every N steps; 0: only at the end "
        "(default: %(default)s)",
    )
    parser.add_argument(
        "--eval-episodes",
        type=int,
        default=300,
        metavar="K",
        help="validation tasks per evaluation, fixed seeds; the first one is also recorded in 3-D; the best "
        "evaluation's policy is kept as best_model.zip "
        "(default: %(default)s)",
    )
    parser.add_argument(
        "--checkpoint-every",
        type=int,
        default=250_000,
        metavar="N",
        help="write checkpoints/ppo_<steps>.zip after every N steps; 0: none (default: %(default)s)",
    )
    parser.add_argument(
        "--hard-seeds",
        type=Path,
        default=None,
        metavar="FILE.json",
        help="policy 'lookahead' with hard_fraction > 0: the training tasks to replay, as written by "
        "python -m agents.training.screening for --env and --env-kwargs (default: "
        f"{HARD_SEEDS.relative_to(HARD_SEEDS.parents[2])}, the lookahead's 665 failures among training seeds "
        "0-17,999 of RandomLine-v3 with default kwargs)",
    )
    parser.add_argument(
        "--device",
        default="auto",
        help="torch device: 'auto' (a GPU when present, else the CPU), 'cpu', 'cuda' (default: %(default)s)",
    )
    parser.add_argument(
        "--spawn", action="store_true", help="also stream the recording live to a rerun viewer started here"
    )
    parser.add_argument("--no-progress-bar", action="store_true", help="hide the progress bar")
    args = parser.parse_args(argv)
    if not isinstance(args.hyperparams, dict):
        parser.error("--hyperparams takes a JSON object, e.g. '{}'")
    args.env_kwargs = cli.env_kwargs(parser, args)
    fixed = sorted(set(args.hyperparams) - set(TRAINING_REWARD_FIELDS))
    if args.resume is not None and fixed:
        parser.error(
            f"a resumed run keeps the checkpoint's hyper-parameters; with --resume, --hyperparams may only change "
            f"{', '.join(TRAINING_REWARD_FIELDS)} (got {', '.join(fixed)})"
        )
    for name in ("n_envs", "eval_episodes"):
        if getattr(args, name) < (1 if name == "n_envs" else 0):
            parser.error(f"--{name.replace('_', '-')} must be >= {1 if name == 'n_envs' else 0}")
    if args.timesteps < 1 or args.eval_every < 0 or args.checkpoint_every < 0:
        parser.error("--timesteps must be >= 1, --eval-every and --checkpoint-every >= 0")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out: Path = args.out
    try:
        seeds.check_training_seed(args.seed, args.n_envs)
        eval_env = gym.make(args.env, **args.env_kwargs)  # bad kwargs fail here, before any process starts
    except (BfrGymError, TypeError) as exc:
        print(f"train.py: error: {exc}", file=sys.stderr)
        return 2
    try:
        if args.resume is not None:
            # A clear message for a foreign or mismatched file; the settings travel inside the model.
            config = config_of(load_policy(args.resume, eval_env, args.env))
            if args.hyperparams:
                config = (config or PPOConfig()).with_overrides(args.hyperparams)
        else:
            config = PPOConfig().with_overrides(args.hyperparams)
    except BfrGymError as exc:
        print(f"train.py: error: {exc}", file=sys.stderr)
        eval_env.close()
        return 2
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    for folder in (out, out / "checkpoints"):
        for leftover in remove_stale_temporaries(folder):
            print(leftover, flush=True)
    # No more than torch was given (OMP_NUM_THREADS; scripts/sweep.py sets it to a trial's CPUs): runs side by side.
    start = time.perf_counter()
    hard_seeds: list[int] | None = None
    if config is not None and config.policy == "lookahead" and config.hard_fraction > 0.0:
        from agents.training.screening import load_seed_pool

        try:
            hard_seeds = load_seed_pool(args.hard_seeds or HARD_SEEDS, args.env, args.env_kwargs)
        except (OSError, ValueError, KeyError, BfrGymError) as exc:
            print(f"train.py: error: --hard-seeds: {exc}", file=sys.stderr)
            eval_env.close()
            return 2
    try:
        eval_env = validation_env(eval_env, config)  # a residual on a prior that needs another kind of id fails here
        venv = make_vec_env(args.env, args.env_kwargs, args.n_envs, config, args.vec, hard_seeds)
    except BfrGymError as exc:
        print(f"train.py: error: {exc}", file=sys.stderr)
        eval_env.close()
        return 2
    # The native envs step in this process, taking turns with torch; worker processes run beside it.
    processes = 0 if isinstance(venv, NativeVecEnv) else args.n_envs
    torch.set_num_threads(min(torch.get_num_threads(), max(1, (os.cpu_count() or 1) - processes)))

    try:
        if args.resume is not None:
            model = with_stdout_logger(PPO.load(args.resume, env=venv, device=args.device))
            model.set_random_seed(args.seed)
            if config is not None:
                model.__dict__["bfr_config"] = config.as_dict()  # with the reward fields as changed
            print(f"resumed {args.resume} at {model.num_timesteps:,} steps", flush=True)
        else:
            assert config is not None
            model = make_model(venv, config, seed=args.seed, device=args.device)
        steps_at_start = int(model.num_timesteps)
        print(
            f"training PPO on {args.env} with {args.n_envs} env(s) on {model.device} from {steps_at_start:,} to "
            f"{args.timesteps:,} steps; writing to {out}",
            flush=True,
        )
        return train(args, model, eval_env, steps_at_start, config, start)
    finally:
        eval_env.close()
        close_vec_env(venv)


def train(
    args: argparse.Namespace,
    model: PPO,
    eval_env: gym.Env[Any, Any],
    steps_at_start: int,
    config: PPOConfig | None,
    start: float,
) -> int:
    out: Path = args.out
    settings = {name: getattr(args, name) for name in ("env", "env_kwargs", "n_envs", "vec", "seed", "timesteps")}
    settings["resume"] = None if args.resume is None else str(args.resume)
    about = about_text(" ".join(sys.argv), settings, None if config is None else describe_config(config))
    recorder = TrainingRecorder(out / "train.rrd", APP_ID, about, spawn=args.spawn)

    def save_model(path: Path) -> None:
        write_atomically(path, lambda tmp: model.save(tmp))

    def save_checkpoint(step: int, suffix: str = "") -> Path:
        path = out / "checkpoints" / f"ppo_{step:09d}{suffix}.zip"
        save_model(path)
        print(f"[checkpoint @ {step:,} steps] {path}", flush=True)
        return path

    validation = Validation(args.env, args.env_kwargs, seeds.VALIDATION_SEED_START, args.eval_episodes)
    best_file, previous_best, line = best_model.for_run(out, validation, args.resume is not None, steps_at_start)
    if line:
        print(line, flush=True)

    def save_best(step: int) -> None:
        assert callback.best is not None  # consider_best sets it before calling this
        best_file.save(lambda tmp: model.save(tmp), Score(*callback.best))

    stop = StopRequest()
    callback = TrainingCallback(
        recorder,
        eval_env,
        seeds.validation_seeds(args.eval_episodes),
        eval_every=args.eval_every if args.eval_episodes else 0,
        checkpoint_every=args.checkpoint_every,
        save_checkpoint=save_checkpoint,
        report=lambda line: print(line, flush=True),
        save_best=save_best,
        best=None if previous_best is None else previous_best.as_tuple(),
        should_stop=lambda: stop.requested,
    )
    final_rate: float | None = None
    signal.signal(signal.SIGTERM, stop)  # `kill PID` (a scheduler's stop) saves like Ctrl-C
    # Explicitly: a process started in the background of a script inherits SIGINT ignored, and would not stop.
    signal.signal(signal.SIGINT, stop)
    keep = out / f"train_until_{steps_at_start:09d}.rrd" if args.resume is not None else None
    try:
        remaining = args.timesteps - steps_at_start
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                callback=callback,
                reset_num_timesteps=args.resume is None,
                progress_bar=not args.no_progress_bar,
            )
        else:
            print(f"the model already has {steps_at_start:,} >= --timesteps steps; nothing to train", flush=True)
        if args.eval_episodes and not stop.requested:
            if callback.last_eval_success_rate is not None and callback.last_eval_step == model.num_timesteps:
                final_rate = callback.last_eval_success_rate  # the last rollout ended with this very evaluation
            else:
                callback.num_timesteps = model.num_timesteps
                final_rate = callback.evaluate()
    except BaseException as exc:
        if not stop.requested:  # a crash; a second Ctrl-C is a stop, even where compiled code made it a SystemError
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            recorder.close(keep_previous_as=keep)  # what was recorded stays readable
            try:
                save_checkpoint(int(model.num_timesteps), "_crashed")
            except Exception as save_error:  # the crash's own error is the one to see
                print(f"could not save a checkpoint after {exc!r}: {save_error!r}", file=sys.stderr)
            raise
    interrupted = stop.requested
    # From here on a second Ctrl-C must not cut the saving short.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    step = int(model.num_timesteps)
    recorder.close(keep_previous_as=keep)
    if interrupted:
        print(f"\ninterrupted at {step:,} steps", flush=True)
        save_checkpoint(step, "_interrupted")
    save_model(out / "model.zip")
    wall = time.perf_counter() - start
    summary = {
        "env_id": args.env,
        "timesteps": step,
        "wall_time_s": round(wall, 3),
        "final_eval_success_rate": final_rate,
        "seed": args.seed,
        "interrupted": interrupted,
        "n_envs": args.n_envs,
        "env_kwargs": args.env_kwargs,
        "hyperparameters": None if config is None else config.as_dict(),
        "resumed_from": None if args.resume is None else str(args.resume),
        "validation": dataclasses.asdict(best_file.validation),
        "evaluations": [
            dict(zip(("timesteps", "success_rate", "mean_joint_margin"), h, strict=True)) for h in callback.history
        ],
        "best_eval": None
        if callback.best is None
        else dict(zip(("success_rate", "mean_joint_margin", "timesteps"), callback.best, strict=True)),
    }
    write_json(out / "summary.json", summary)
    trained = step - steps_at_start
    print(
        f"{'stopped' if interrupted else 'done'}: {step:,} steps ({trained:,} in this run, "
        f"{trained / max(wall, 1e-9):.0f} steps/s over {wall:.0f} s); final evaluation success rate "
        f"{'-' if final_rate is None else f'{final_rate:.2f}'}; wrote model.zip, summary.json, train.rrd to {out}",
        flush=True,
    )
    return INTERRUPTED_STATUS if interrupted else 0


if __name__ == "__main__":
    raise SystemExit(main())
