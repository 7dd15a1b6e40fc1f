"""Compare the zero policy, the eq. (13) joint-limit avoidance baseline, a learned PPO policy and, on request,
the search planner (an upper bound that sees the simulator, not a policy) on the same held-out tasks.

Tasks: ``--episodes`` (500) consecutive seeds from ``--seed`` (default the first held-out seed, 10,000,000;
the training and validation seeds lie below it: :mod:`agents.seeds`). ``--policies`` chooses the rows.
Outputs in ``--out``:

* ``summary.json``: ``env_id``, ``episodes``, ``seed``, ``model``, per policy ``success_rate`` with its 95 %
  Wilson interval (``success_ci_low``, ``success_ci_high``), ``mean_joint_margin``, ``min_joint_margin``,
  ``max_bound_usage``, ``violations``, ``mean_final_position_error``, ``mean_final_orientation_error``,
  ``mean_return`` (definitions: :mod:`agents.evaluation`); ``paired_vs_baseline`` (per policy the tasks won,
  lost and tied against eq. 13, and the exact sign test's p); ``infeasible_tasks`` (with the planner: the
  tasks it proved infeasible for any policy).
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
import json
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any, Final, cast

import gymnasium as gym
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import bfr_gym
from agents import seeds
from agents.evaluation import DEFAULT_POLICIES, POLICY_NAMES, Episode, EvaluationSetup, Job, run_jobs, summarise
from agents.files import remove_stale_temporaries, write_atomically, write_json, write_text
from agents.ppo import SHIPPED_POLICIES, load_policy
from agents.statistics import PairedComparison, paired_comparison
from bfr_gym import recording
from bfr_gym.errors import BfrGymError

APP_ID: Final = "bfr_gym_evaluate"
#: The environment of the default --env, whose shipped policy is the default --model.
DEFAULT_ENV: Final = "bfr_gym/RandomLine-v1"
#: The checkout this script lies in, if it runs from one (paths inside it are shown relative to it).
CHECKOUT: Final = Path(__file__).resolve().parents[1]
#: Timeline of the per-task series in ``eval.rrd``: the task's index.
TASK: Final = "task"
LABELS: Final = {
    "zero": "zero (q̇_n = 0)",
    "baseline": "eq. 13 baseline",
    "ppo": "learned (PPO)",
    "search": "search planner (upper bound, sees the simulator)",
}
COLOURS: Final = {"zero": "tab:gray", "baseline": "tab:blue", "ppo": "tab:orange", "search": "tab:green"}
_RGB: Final = {"zero": (128, 128, 128), "baseline": (31, 119, 180), "ppo": (255, 127, 14), "search": (44, 160, 44)}
METRIC_LABELS: Final = {
    "success_rate": "success rate",
    "mean_joint_margin": "mean joint margin",
    "min_joint_margin": "min joint margin",
    "max_bound_usage": "max bound usage",
    "violations": "violations (steps)",
    "mean_final_position_error": "final position error [m]",
    "mean_final_orientation_error": "final orientation error [rad]",
    "mean_return": "mean return",
}


def shown_path(path: Path) -> str:
    """``path`` relative to the checkout when inside it (a source or editable install), else as it is (the
    package installed into site-packages)."""
    return str(path.relative_to(CHECKOUT)) if path.is_relative_to(CHECKOUT) else str(path)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="evaluate.py",
        description=(
            "Run the zero policy, the eq. (13) joint-limit avoidance baseline and a learned PPO policy (or the "
            "--policies chosen, the search planner among them) on the same held-out tasks and write summary.json, "
            "comparison.md, evaluation.png and eval.rrd (rerun) to --out. Success rates come with 95 % confidence "
            "intervals, and every policy is compared with eq. 13 task by task (wins, losses, exact sign test)."
        ),
        epilog=(
            "Metrics per policy: success_rate (info['is_success'] at the episode's end); mean_joint_margin (per "
            "episode the MEAN over its steps of info['joint_margin'], the normalised distance of the joint nearest "
            "to its limit, 1 at mid-range and 0 at the limit; then averaged over episodes); min_joint_margin "
            "(smallest single step); max_bound_usage (largest deviation / bound in a free axis, 1 at the bound); "
            "violations (steps with info['cost'] > 0); mean_final_position_error [m] and "
            "mean_final_orientation_error [rad] (last step against the goal, the end of the path); mean_return.\n"
            f"Held-out seeds start at {seeds.TEST_SEED_START:,}; training uses seeds below "
            f"{seeds.TRAIN_SEED_END:,} and validation seeds from {seeds.VALIDATION_SEED_START:,} (agents/seeds.py).\n"
            "Exit status: 0 on success, 2 for bad arguments or a policy that does not fit the environment."
        ),
    )
    parser.add_argument(
        "--env", default=DEFAULT_ENV, choices=bfr_gym.ENV_IDS, help="environment id (default: %(default)s)"
    )
    parser.add_argument(
        "--env-kwargs",
        type=json.loads,
        default={},
        metavar="JSON",
        help="keyword arguments of gymnasium.make as a JSON object (default: none)",
    )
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
        f"{','.join(DEFAULT_POLICIES)}); search is the planner of agents/planner.py: it rolls the simulator out "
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
    if not isinstance(args.env_kwargs, dict):
        parser.error('--env-kwargs takes a JSON object, e.g. \'{"free_axes": "ry"}\'')
    unknown = [name for name in args.policies if name not in POLICY_NAMES]
    if unknown or not args.policies or len(set(args.policies)) != len(args.policies):
        parser.error(f"--policies takes distinct names from {', '.join(POLICY_NAMES)}, got {','.join(args.policies)}")
    args.policies = tuple(name for name in POLICY_NAMES if name in args.policies)  # report order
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


# -- reports ---------------------------------------------------------------------------------------------


def _format(key: str, value: float) -> str:
    if key == "violations":
        return f"{int(value)}"
    if key.startswith("mean_final"):
        return f"{value:.2e}"
    return f"{value:.3f}"


def paired_with_baseline(results: dict[str, list[Episode]]) -> dict[str, PairedComparison]:
    """Every other policy's successes against eq. 13's on the same tasks (none without the baseline)."""
    if "baseline" not in results:
        return {}
    baseline = [e.success for e in results["baseline"]]
    return {
        name: paired_comparison([e.success for e in episodes], baseline)
        for name, episodes in results.items()
        if name != "baseline"
    }


def infeasible_seeds(results: dict[str, list[Episode]]) -> list[int]:
    """Tasks the search planner proved infeasible for any policy (none without the planner)."""
    return [e.seed for e in results.get("search", []) if e.feasible is False]


def comparison_markdown(
    env_id: str,
    model: str | None,
    first_seed: int,
    summary: dict[str, dict[str, Any]],
    results: dict[str, list[Episode]],
) -> str:
    n = len(next(iter(results.values())))
    keys = list(METRIC_LABELS)
    lines = [
        f"# {env_id}: {n} held-out tasks (seeds {first_seed:,} to {first_seed + n - 1:,})",
        "",
        f"Learned policy: `{model}`" if model else "No learned policy.",
        "",
        "| policy | " + " | ".join(METRIC_LABELS[k] for k in keys) + " |",
        "|---|" + "---:|" * len(keys),
    ]
    for name, metrics in summary.items():
        cells = [_format(k, metrics[k]) for k in keys]
        cells[0] += f" [{metrics['success_ci_low']:.3f}, {metrics['success_ci_high']:.3f}]"
        lines.append(f"| {LABELS[name]} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Success rate: with its 95 % confidence interval (Wilson). "
        "Joint margin: normalised distance of the joint nearest to its limit (1 at mid-range, 0 at the limit); "
        "per episode the mean over its steps, then averaged over episodes (min: smallest single step). "
        "Bound usage: deviation / bound in the free axes (1 at the bound). Violations: steps with `cost > 0`. "
        "Final errors: last step against the goal (end of the path).",
        "",
    ]
    for name, paired in paired_with_baseline(results).items():
        lines.append(
            f"* {LABELS[name]} vs eq. 13 baseline, task by task: {paired.wins} won, {paired.losses} lost, "
            f"{paired.ties} tied (exact sign test p = {paired.p_value:.3g})"
        )
    if "ppo" in results:
        ppo = results["ppo"]
        for other in ("baseline", "zero"):
            if other not in results:
                continue
            won = [p.seed for p, o in zip(ppo, results[other], strict=True) if p.success and not o.success]
            lost = [p.seed for p, o in zip(ppo, results[other], strict=True) if o.success and not p.success]
            higher = sum(p.joint_margin > o.joint_margin for p, o in zip(ppo, results[other], strict=True))
            lines.append(
                f"* learned vs {LABELS[other]}: succeeds where it fails on {len(won)} task(s) {won[:10]}, fails where "
                f"it succeeds on {len(lost)} {lost[:10]}; higher mean joint margin on {higher} of {n} tasks."
            )
    infeasible = infeasible_seeds(results)
    if "search" in results:
        feasible = [k for k, e in enumerate(results["search"]) if e.seed not in infeasible]
        line = (
            f"* proven infeasible for any policy (the search planner's wrist-reach check): {len(infeasible)} task(s) "
        )
        line += f"{infeasible}"
        if feasible:
            rates = (f"{LABELS[n]} {np.mean([runs[k].success for k in feasible]):.3f}" for n, runs in results.items())
            line += f"; success on the other {len(feasible)}: " + ", ".join(rates)
        lines.append(line)
    failures = {name: [e for e in episodes if not e.success] for name, episodes in results.items()}
    for name, failed in failures.items():
        reasons: dict[str, int] = {}
        for e in failed:
            reasons[e.end_reason] = reasons.get(e.end_reason, 0) + 1
        text = ", ".join(f"{reason}: {count}" for reason, count in sorted(reasons.items())) or "none"
        lines.append(f"* failures of {LABELS[name]}: {text}")
    return "\n".join(lines) + "\n"


def make_figure(summary: dict[str, dict[str, Any]], results: dict[str, list[Episode]]) -> Figure:
    names = list(results)
    fig = Figure(figsize=(14, 9), layout="constrained")
    FigureCanvasAgg(fig)
    (ax_rate, ax_margin), (ax_dist, ax_pair) = fig.subplots(2, 2)
    positions = np.arange(len(names))
    colours = [COLOURS[n] for n in names]
    labels = [LABELS[n] for n in names]
    rates = [summary[n]["success_rate"] for n in names]
    ax_rate.bar(positions, rates, color=colours)
    for x, rate in zip(positions, rates, strict=True):
        ax_rate.text(x, rate + 0.01, f"{rate:.2f}", ha="center", va="bottom")
    ax_rate.set(xticks=positions, xticklabels=labels, ylim=(0, 1.1), ylabel="success rate", title="(a) success rate")
    margins = [np.array([e.joint_margin for e in results[n]]) for n in names]
    means = [float(m.mean()) for m in margins]
    errors = [float(m.std(ddof=1) / np.sqrt(m.size)) if m.size > 1 else 0.0 for m in margins]
    ax_margin.bar(positions, means, yerr=errors, capsize=6, color=colours)
    for x, mean, error in zip(positions, means, errors, strict=True):
        ax_margin.text(x + 0.08, mean + error, f"{mean:.3f}", ha="left", va="bottom")
    ax_margin.set(
        xticks=positions,
        xticklabels=labels,
        ylabel="mean joint margin (±1 s.e.)",
        title="(b) mean joint margin per episode (1: mid-range, 0: at a limit)",
    )
    _distributions(ax_dist, margins, labels, colours)
    _pairs(ax_pair, results)
    n = len(results[names[0]])
    fig.suptitle(f"{n} held-out tasks: " + ", ".join(LABELS[name] for name in names), fontsize=13)
    return fig


def _distributions(ax: Axes, margins: list[Any], labels: list[str], colours: list[str]) -> None:
    parts = ax.violinplot(margins, showmeans=True, showextrema=True)
    bodies = cast(list[Any], parts["bodies"])
    for body, colour in zip(bodies, colours, strict=True):
        body.set_facecolor(colour)
        body.set_alpha(0.5)
    ax.set(
        xticks=np.arange(1, len(labels) + 1),
        xticklabels=labels,
        ylabel="mean joint margin of an episode",
        title="(c) distribution over tasks",
    )
    ax.grid(alpha=0.3, axis="y")


def _pairs(ax: Axes, results: dict[str, list[Episode]]) -> None:
    names = list(results)
    other = "baseline" if "baseline" in results else names[0]
    mine = names[-1]
    a = np.array([e.joint_margin for e in results[other]])
    b = np.array([e.joint_margin for e in results[mine]])
    success = np.array([e.success for e in results[mine]])
    ax.scatter(a[success], b[success], s=16, color=COLOURS[mine], label=f"{LABELS[mine]} succeeded")
    ax.scatter(a[~success], b[~success], s=30, marker="x", color="tab:red", label=f"{LABELS[mine]} failed")
    top = float(max(a.max(), b.max(), 0.1)) * 1.05
    ax.plot([0, top], [0, top], color="black", lw=0.8, ls="--", label="equal")
    ax.set(
        xlim=(0, top),
        ylim=(0, top),
        xlabel=f"{LABELS[other]}: mean joint margin",
        ylabel=f"{LABELS[mine]}: mean joint margin",
        title="(d) per task",
    )
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)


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
            sinks: list[Any] = [rr.FileSink(str(tmp))]
            if spawn:
                rr.spawn(connect=False)
                sinks.append(rr.GrpcSink())
            stream.set_sinks(*sinks, default_blueprint=layout)
            stream.log("comparison", rr.TextDocument(markdown, media_type=rr.MediaType.MARKDOWN), static=True)
            for metric in ("joint_margin", "return", "success"):
                for name in names:
                    stream.log(
                        f"episodes/{metric}/{name}",
                        rr.SeriesPoints(names=[LABELS[name]], colors=[_RGB[name]], marker_sizes=[3.0]),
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
