"""Compare the zero policy, the eq. (13) joint-limit avoidance baseline, eq. 13 with lookahead (model-based,
agents/policies/lookahead.py), a learned PPO policy and, on request, the search planner (an upper bound that sees the
simulator, not a policy) on the same held-out tasks.

Tasks: ``--episodes`` (500) consecutive seeds from ``--seed`` (default the first held-out seed, 10,000,000;
the training and validation seeds lie below it: :mod:`agents.common.seeds`). ``--policies`` chooses the rows.
Outputs in ``--out``:

* ``summary.json``: ``env_id``, ``episodes``, ``seed``, ``model``, per policy ``success_rate`` with its 95 %
  Wilson interval (``success_ci_low``, ``success_ci_high``), ``mean_joint_margin``, ``min_joint_margin``,
  ``max_bound_usage``, ``violations``, ``mean_final_position_error``, ``mean_final_orientation_error``,
  ``mean_return`` (definitions: :mod:`agents.evaluation.rollouts`); ``paired_vs_baseline`` (per policy the tasks won,
  lost and tied against eq. 13, and the exact sign test's p); ``learned_vs_hand_coded`` (the same for the learned
  policy against each hand-coded one, the strongest first: the obstacle repulsion, the lookahead, eq. 13, zero);
  ``infeasible_tasks`` (with the planner: the tasks it proved infeasible for any policy).
* ``comparison.md``: the same as a table, and where the policies' outcomes differ.
* ``evaluation.png``: success rates and mean joint margins as bars, the per-task margins as distributions
  and one policy against the baseline per task.
* ``eval.rrd``: rerun recording: per-task metrics, and the first ``--record`` tasks in 3-D for every policy.

    .venv/bin/python scripts/evaluate.py --out runs/eval              # the shipped policy, 500 tasks
    .venv/bin/python scripts/evaluate.py --policies baseline,search   # eq. 13 against the planner's upper bound
    .venv/bin/python scripts/evaluate.py --model runs/ppo/model.zip --episodes 200
"""

from __future__ import annotations

# isort: split
import argparse
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any, Final

import gymnasium as gym
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from agents.common import cli, seeds
from agents.common.files import remove_stale_temporaries, write_atomically, write_json, write_text
from agents.evaluation.report import (
    LABELS,
    RGB,
    comparison_markdown,
    infeasible_seeds,
    learned_vs_hand_coded,
    make_figure,
    paired_with_baseline,
    task_outcomes,
)
from agents.evaluation.rollouts import (
    DEFAULT_POLICIES,
    OBSTACLE_POLICIES,
    POLICY_NAMES,
    Episode,
    EvaluationSetup,
    Job,
    run_jobs,
    summarise,
)
from agents.training.ppo import SHIPPED_POLICIES, load_policy
from bfr_gym import obstacle_recording, recording
from bfr_gym.errors import BfrGymError

APP_ID: Final = "bfr_gym_evaluate"
#: The environment of the default --env, whose shipped policy is the default --model.
DEFAULT_ENV: Final = seeds.DEFAULT_ENV_ID
#: The checkout this script lies in, if it runs from one (paths inside it are shown relative to it).
CHECKOUT: Final = Path(__file__).resolve().parents[1]
#: Timeline of the per-task series in ``eval.rrd``: the task's index.
TASK: Final = "task"


def shown_path(path: Path) -> str:
    """``path`` relative to the checkout when inside it (a source or editable install), else as it is (the
    package installed into site-packages)."""
    return str(path.relative_to(CHECKOUT)) if path.is_relative_to(CHECKOUT) else str(path)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="evaluate.py",
        description=(
            "Run the zero policy, the eq. (13) joint-limit avoidance baseline, eq. 13 with lookahead and a learned "
            "PPO policy (or the --policies chosen, the search planner among them) on the same held-out tasks and "
            "write summary.json, comparison.md, evaluation.png and eval.rrd (rerun) to --out. Success rates come "
            "with 95 % confidence intervals, and every policy is compared with eq. 13 task by task (wins, losses, "
            "exact sign test)."
        ),
        epilog=(
            "Metrics per policy: success_rate (info['is_success'] at the episode's end); mean_joint_margin (per "
            "episode the MEAN over its steps of info['joint_margin'], the normalised distance of the joint nearest "
            "to its limit, 1 at mid-range and 0 at the limit; then averaged over episodes); min_joint_margin "
            "(smallest single step); max_bound_usage (largest deviation / bound in a free axis, 1 at the bound); "
            "violations (steps with info['cost'] > 0); mean_final_position_error [m] and "
            "mean_final_orientation_error [rad] (last step against the goal, the end of the path); mean_return.\n"
            f"Held-out seeds start at {seeds.TEST_SEED_START:,}; training uses seeds below "
            f"{seeds.TRAIN_SEED_END:,} and validation seeds from {seeds.VALIDATION_SEED_START:,} "
            "(agents/common/seeds.py).\n"
            "Exit status: 0 on success, 2 for bad arguments or a policy that does not fit the environment."
        ),
    )
    cli.add_env_arguments(parser, DEFAULT_ENV)
    parser.add_argument(
        "--model",
        type=Path,
        default=None,
        metavar="PATH.zip",
        help="learned policy (a stable-baselines3 PPO .zip, e.g. from scripts/train.py); default: the shipped "
        f"policy {shown_path(SHIPPED_POLICIES[DEFAULT_ENV])}. "
        "One whose observation or action space differs from the env's is refused",
    )
    parser.add_argument("--episodes", type=int, default=500, metavar="N", help="held-out tasks (default: %(default)s)")
    parser.add_argument(
        "--policies",
        type=lambda text: tuple(name.strip() for name in text.split(",") if name.strip()),
        default=DEFAULT_POLICIES,
        metavar="NAMES",
        help=f"comma-separated policies to run, from {', '.join(POLICY_NAMES)} (default: "
        f"{','.join(DEFAULT_POLICIES)}); lookahead is agents/policies/lookahead.py, eq. 13 plus anticipation of "
        "the joint "
        "margins along the known path (model-based, not learned); repulsion, on the obstacle ids only, is "
        "agents/policies/obstacle_avoidance.py, eq. 13 plus closest-point obstacle repulsion; witness, on the "
        "obstacle ids only, tracks the obstacle sampler's evidence of a solution (agents/policies/witness.py; "
        "privileged, not a policy); search is the planner of agents/policies/planner.py: it rolls the simulator out "
        "to find a successful action sequence per task, an upper bound for policies (about 95 s more for 500 "
        "tasks with 2 workers), and it proves some tasks infeasible for any policy, which are then reported "
        "separately",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=seeds.TEST_SEED_START,
        help="seed of the first task; task k uses seed + k; must be >= %(default)s (held-out range)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=min(2, os.cpu_count() or 1),
        metavar="W",
        help="worker processes for the rollouts; 1 runs them here (default: %(default)s)",
    )
    parser.add_argument(
        "--record",
        type=int,
        default=3,
        metavar="K",
        help="tasks whose rollouts of every policy go to eval.rrd in 3-D (default: %(default)s)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("runs/eval"),
        metavar="DIR",
        help="output directory, created if missing; files of the same names are replaced (default: %(default)s)",
    )
    parser.add_argument("--spawn", action="store_true", help="also show eval.rrd in a rerun viewer started here")
    args = parser.parse_args(argv)
    args.env_kwargs = cli.env_kwargs(parser, args)
    unknown = [name for name in args.policies if name not in POLICY_NAMES]
    if unknown or not args.policies or len(set(args.policies)) != len(args.policies):
        parser.error(f"--policies takes distinct names from {', '.join(POLICY_NAMES)}, got {','.join(args.policies)}")
    args.policies = tuple(name for name in POLICY_NAMES if name in args.policies)  # report order
    obstacle_only = [name for name in OBSTACLE_POLICIES if name in args.policies]
    if obstacle_only and "Obstacle" not in args.env:
        parser.error(
            f"--policies {','.join(obstacle_only)} needs an obstacle id (bfr_gym/ObstacleLine-v3), not {args.env}"
        )
    if args.episodes < 1 or args.workers < 1 or args.record < 0:
        parser.error("--episodes and --workers must be >= 1, --record >= 0")
    if args.seed < seeds.TEST_SEED_START:
        parser.error(f"--seed must be >= {seeds.TEST_SEED_START:,}: lower seeds are used for training and validation")
    return args


# -- running ---------------------------------------------------------------------------------------------


def evaluate(
    setup: EvaluationSetup, task_seeds: Sequence[int], record: int, workers: int, policies: Sequence[str]
) -> dict[str, list[Episode]]:
    """Every policy on every task, interleaved so that progress is even; prints a progress line now and then."""
    jobs = [Job(name, seed, k < record) for k, seed in enumerate(task_seeds) for name in policies]
    results: dict[str, dict[int, Episode]] = {name: {} for name in policies}
    every = max(1, len(jobs) // 20)
    start = time.perf_counter()
    for done, (job, episode) in enumerate(run_jobs(setup, jobs, workers), start=1):
        results[job.policy][job.seed] = episode
        if done % every == 0 or done == len(jobs):
            elapsed = time.perf_counter() - start
            rates = ", ".join(
                f"{name} {np.mean([e.success for e in got.values()]):.2f}" for name, got in results.items() if got
            )
            print(
                f"[{done:>4}/{len(jobs)}] {elapsed:6.1f} s, about {elapsed / done * (len(jobs) - done):4.0f} s left; "
                f"success so far: {rates}",
                flush=True,
            )
    return {name: [got[s] for s in task_seeds] for name, got in results.items()}


def write_recording(path: Path, results: dict[str, list[Episode]], kinematics: Any, markdown: str, spawn: bool) -> None:
    names = list(results)
    recorded = [k for k, e in enumerate(results[names[0]]) if e.trajectory is not None]

    def prefix(k: int, name: str) -> str:
        return f"rollouts/task_{results[name][k].seed}/{name}"

    tabs = [
        rrb.Horizontal(
            *(
                rrb.Vertical(
                    rrb.Spatial3DView(origin=f"{prefix(k, n)}/world", name=f"{LABELS[n]}: {results[n][k].end_reason}"),
                    rrb.TimeSeriesView(
                        origin=f"{prefix(k, n)}/joints",
                        name="q_i / q_max_i",
                        axis_y=rrb.ScalarAxis(range=(-1.05, 1.05)),
                    ),
                    row_shares=[3, 2],
                )
                for n in names
            ),
            name=f"task {results[names[0]][k].seed}",
        )
        for k in recorded
    ]
    overview = rrb.Horizontal(
        rrb.TextDocumentView(origin="/comparison", name="comparison"),
        rrb.Vertical(
            rrb.TimeSeriesView(origin="/episodes/joint_margin", name="mean joint margin per task"),
            rrb.TimeSeriesView(origin="/episodes/return", name="return per task"),
            rrb.TimeSeriesView(
                origin="/episodes/success", name="success per task (1/0)", axis_y=rrb.ScalarAxis(range=(-0.1, 1.1))
            ),
        ),
        column_shares=[2, 3],
        name="comparison",
    )
    layout = rrb.Blueprint(
        rrb.Tabs(overview, *tabs),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TASK),
    )

    def write(tmp: Path) -> None:
        with rr.RecordingStream(APP_ID) as stream:
            stream.set_sinks(*cli.rerun_sinks(tmp, spawn), default_blueprint=layout)
            stream.log("comparison", rr.TextDocument(markdown, media_type=rr.MediaType.MARKDOWN), static=True)
            for metric in ("joint_margin", "return", "success"):
                for name in names:
                    stream.log(
                        f"episodes/{metric}/{name}",
                        rr.SeriesPoints(names=[LABELS[name]], colors=[RGB[name]], marker_sizes=[3.0]),
                        static=True,
                    )
            index = [rr.TimeColumn(TASK, sequence=np.arange(len(results[names[0]])))]
            for name, episodes in results.items():
                columns = {
                    "joint_margin": [e.joint_margin for e in episodes],
                    "return": [e.episode_return for e in episodes],
                    "success": [float(e.success) for e in episodes],
                }
                for metric, values in columns.items():
                    stream.send_columns(
                        f"episodes/{metric}/{name}", indexes=index, columns=rr.Scalars.columns(scalars=values)
                    )
            for k in recorded:
                for name in names:
                    episode = results[name][k]
                    assert episode.trajectory is not None
                    stream.reset_time()
                    stream.set_time(TASK, sequence=k)  # on the task timeline the scene shows the final pose
                    recording.log_trajectory(
                        prefix(k, name),
                        episode.trajectory,
                        kinematics,
                        free_axes=episode.free_axes,
                        path_points=episode.path_points,
                        task_frame=episode.task_frame,
                        critical_fraction=0.9,
                        recording=stream,
                    )
                    if episode.trajectory.clearance is not None:
                        obstacle_recording.log_obstacles(
                            prefix(k, name), episode.obstacles, episode.trajectory.time,
                            episode.trajectory.clearance, recording=stream,
                        )  # fmt: skip

    write_atomically(path, write)


# -- main ------------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    start = time.perf_counter()
    try:
        env = gym.make(args.env, **args.env_kwargs)
    except (BfrGymError, TypeError) as exc:
        print(f"evaluate.py: error: {exc}", file=sys.stderr)
        return 2
    kinematics = env.unwrapped.kinematics  # type: ignore[attr-defined]
    model_path: Path | None = None
    if "ppo" in args.policies:
        model_path = args.model if args.model is not None else SHIPPED_POLICIES[DEFAULT_ENV]
    try:
        if model_path is not None:
            load_policy(model_path, env, args.env)
    except BfrGymError as exc:
        print(f"evaluate.py: error: {exc}", file=sys.stderr)
        return 2
    finally:
        env.close()

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    for leftover in remove_stale_temporaries(out):
        print(leftover, flush=True)
    task_seeds = seeds.held_out_seeds(args.episodes, args.seed - seeds.TEST_SEED_START)
    setup = EvaluationSetup(args.env, args.env_kwargs, None if model_path is None else str(model_path))
    print(
        f"evaluating {', '.join(args.policies)} on {args.env}: {args.episodes} tasks from seed {args.seed:,}, "
        f"{args.workers} worker(s)" + ("" if model_path is None else f"; learned policy {model_path}"),
        flush=True,
    )
    results = evaluate(setup, task_seeds, args.record, args.workers, args.policies)
    summary = {name: summarise(episodes) for name, episodes in results.items()}
    markdown = comparison_markdown(
        args.env, None if model_path is None else str(model_path), args.seed, summary, results
    )
    fig = make_figure(summary, results)
    write_atomically(out / "evaluation.png", lambda tmp: fig.savefig(tmp, format="png", dpi=100))
    write_text(out / "comparison.md", markdown)
    write_recording(out / "eval.rrd", results, kinematics, markdown, args.spawn)
    write_json(
        out / "summary.json",
        {
            "env_id": args.env,
            "episodes": args.episodes,
            "seed": args.seed,
            "model": None if model_path is None else str(model_path),
            "wall_time_s": round(time.perf_counter() - start, 3),
            "policies": summary,
            "infeasible_tasks": infeasible_seeds(results) if "search" in results else None,
            "paired_vs_baseline": {name: asdict(p) for name, p in paired_with_baseline(results).items()},
            "learned_vs_hand_coded": {name: asdict(p) for name, p in learned_vs_hand_coded(results).items()},
            # Every task's outcome per policy, so that anyone can recompute the statistics.
            "tasks": {name: task_outcomes(episodes) for name, episodes in results.items()},
        },
    )
    print()
    print(markdown)
    print(
        f"wrote summary.json, comparison.md, evaluation.png, eval.rrd to {out} in {time.perf_counter() - start:.0f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
