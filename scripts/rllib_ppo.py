"""Train RLlib's PPO (new API stack) on a bfr_gym env id, unmodified, on local Ray or a Ray cluster.

The ids are registered in every Ray worker by a ``worker_process_setup_hook`` that imports ``bfr_gym``, so
RLlib's env runners ``gymnasium.make`` the id as it is. RLlib's own pip extra pins ``gymnasium==1.2.2``, which
conflicts with the 1.4.0 this project pins; this project's ``rllib`` extra installs RLlib's other dependencies
instead (tested with gymnasium 1.4.0 and ray 2.60.0):

    .venv/bin/pip install -c requirements.lock -e ".[rllib]"
    .venv/bin/python scripts/rllib_ppo.py --iterations 5

Every iteration prints the env steps it sampled; an iteration with none (RLlib restarts failed env runners
and returns from ``train()`` without an exception) ends the run with status 1 and says so. ``--out`` saves
the algorithm (``Algorithm.from_checkpoint``) at the end and on Ctrl-C/SIGTERM (exit status 130).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import ray
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.utils.metrics import (
    ENV_RUNNER_RESULTS,
    EPISODE_RETURN_MEAN,
    NUM_ENV_STEPS_SAMPLED,
    NUM_ENV_STEPS_SAMPLED_LIFETIME,
)

from agents.common import cli
from agents.sweep.ray_workers import SETUP_HOOK

INTERRUPTED_STATUS: Final = 130


class NoStepsSampled(RuntimeError):
    """An RLlib iteration that sampled no env step: its env runners failed."""


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="rllib_ppo.py",
        description=(
            "Train RLlib's PPO (new API stack) on a bfr_gym env id for a few iterations and print per iteration the "
            "env steps sampled and the mean episode return; fail loudly when an iteration sampled no env step. Needs "
            "the rllib extra: pip install -c requirements.lock -e '.[rllib]'."
        ),
        epilog="Exit status: 0 on completion, 1 when an iteration sampled no env step, 130 after Ctrl-C/SIGTERM, "
        "2 for bad arguments.",
    )
    cli.add_env_arguments(parser)
    parser.add_argument(
        "--iterations", type=int, default=5, metavar="N", help="Algorithm.train() calls (default: %(default)s)"
    )
    parser.add_argument(
        "--num-env-runners",
        type=int,
        default=1,
        metavar="K",
        help="remote env runners (Ray actors); 0 samples in this process (default: %(default)s)",
    )
    parser.add_argument(
        "--train-batch", type=int, default=1000, metavar="N", help="env steps per iteration (default: %(default)s)"
    )
    parser.add_argument(
        "--minibatch", type=int, default=250, metavar="N", help="SGD minibatch size (default: %(default)s)"
    )
    parser.add_argument(
        "--epochs", type=int, default=4, metavar="N", help="passes over each batch (default: %(default)s)"
    )
    parser.add_argument("--seed", type=int, default=0, help="RLlib's seed (default: %(default)s)")
    parser.add_argument(
        "--num-cpus",
        type=int,
        default=os.cpu_count() or 1,
        metavar="C",
        help="CPUs of the local Ray instance (default: %(default)s); ignored with --address",
    )
    parser.add_argument(
        "--address", default=None, help="a running Ray cluster to join (HEAD:6379, or 'auto'); default: local Ray"
    )
    parser.add_argument(
        "--out", type=Path, default=None, metavar="DIR", help="save the algorithm there at the end (default: not saved)"
    )
    args = parser.parse_args(argv)
    args.env_kwargs = cli.env_kwargs(parser, args)
    if (
        min(args.iterations, args.train_batch, args.minibatch, args.epochs, args.num_cpus) < 1
        or args.num_env_runners < 0
    ):
        parser.error(
            "--iterations, --train-batch, --minibatch, --epochs and --num-cpus must be >= 1, --num-env-runners >= 0"
        )
    if args.minibatch > args.train_batch:
        parser.error("--minibatch must not exceed --train-batch")
    return args


def sampled_steps(result: dict[str, Any], iteration: int) -> tuple[int, int]:
    """The env steps an iteration sampled and the lifetime total; :class:`NoStepsSampled` when it sampled none."""
    runners = result.get(ENV_RUNNER_RESULTS) or {}
    steps = int(runners.get(NUM_ENV_STEPS_SAMPLED, 0))
    if steps <= 0:
        raise NoStepsSampled(
            f"iteration {iteration} sampled no env step: RLlib's env runners failed and were restarted (their "
            "errors are in the log above); train() returned without an exception"
        )
    return steps, int(runners.get(NUM_ENV_STEPS_SAMPLED_LIFETIME, steps))


def make_config(args: argparse.Namespace) -> PPOConfig:
    return (
        PPOConfig()  # type: ignore[no-untyped-call]
        .environment(args.env, env_config=args.env_kwargs)  # the id as it is: gymnasium.make(id, **env_kwargs)
        .env_runners(num_env_runners=args.num_env_runners, num_envs_per_env_runner=1)
        .training(train_batch_size_per_learner=args.train_batch, minibatch_size=args.minibatch, num_epochs=args.epochs)
        .fault_tolerance(restart_failed_env_runners=False)  # a failing env runner raises instead of sampling nothing
        .debugging(seed=args.seed)
    )


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    ray.init(
        address=args.address,
        num_cpus=None if args.address else args.num_cpus,
        include_dashboard=False,
        runtime_env={"worker_process_setup_hook": SETUP_HOOK},
    )
    signal.signal(signal.SIGTERM, _interrupt)
    status = 0
    algo = None
    try:
        algo = make_config(args).build_algo()
        start = time.perf_counter()
        for iteration in range(1, args.iterations + 1):
            result = algo.train()  # type: ignore[no-untyped-call]
            steps, lifetime = sampled_steps(result, iteration)
            ret = (result.get(ENV_RUNNER_RESULTS) or {}).get(EPISODE_RETURN_MEAN)
            print(
                f"iteration {iteration}/{args.iterations}: {steps} env steps ({lifetime} in all), episode return "
                f"mean {'-' if ret is None else f'{float(ret):.2f}'}, {time.perf_counter() - start:.0f} s",
                flush=True,
            )
    except KeyboardInterrupt:
        status = INTERRUPTED_STATUS
        print("interrupted", flush=True)
    except NoStepsSampled as exc:
        print(f"rllib_ppo.py: error: {exc}", file=sys.stderr, flush=True)
        status = 1
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # saving must not be cut short
        if algo is not None:
            if args.out is not None:
                path = algo.save_to_path(str(args.out.resolve()))
                print(f"saved the algorithm to {path}", flush=True)
            algo.stop()  # type: ignore[no-untyped-call]
        ray.shutdown()
    return status


if __name__ == "__main__":
    raise SystemExit(main())
