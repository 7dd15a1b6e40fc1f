"""The reports of ``scripts/evaluate.py``: the comparison table in Markdown and the evaluation figure, from
the episodes of every policy on the same tasks (:mod:`agents.evaluation.rollouts`)."""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from typing import Any, Final, cast

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, MaxNLocator

from agents.evaluation.rollouts import Episode
from agents.evaluation.statistics import PairedComparison, paired_comparison, sign_test

LABELS: Final = {
    "zero": "zero (q̇_n = 0)",
    "baseline": "eq. 13 baseline",
    "lookahead": "eq. 13 + lookahead (model-based, not learned)",
    "repulsion": "lookahead + obstacle repulsion (model-based, not learned)",
    "ppo": "learned (PPO)",
    "witness": "witness tracking (reads the sampler's certificate; not a policy)",
    "search": "search planner (upper bound, sees the simulator)",
}
#: Names for the figure's narrow places.
SHORT_LABELS: Final = {
    "zero": "zero", "baseline": "eq. 13", "lookahead": "eq. 13 + lookahead", "repulsion": "repulsion",
    "ppo": "learned (PPO)", "witness": "witness tracking", "search": "search planner",
}  # fmt: skip
COLOURS: Final = {
    "zero": "tab:gray", "baseline": "tab:blue", "lookahead": "tab:purple", "repulsion": "tab:brown",
    "ppo": "tab:orange", "witness": "tab:olive", "search": "tab:green",
}  # fmt: skip
RGB: Final = {
    "zero": (128, 128, 128), "baseline": (31, 119, 180), "lookahead": (148, 103, 189), "repulsion": (140, 86, 75),
    "ppo": (255, 127, 14), "witness": (188, 189, 34), "search": (44, 160, 44),
}  # fmt: skip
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


#: The hand-coded policies, the strongest first (chosen on validation tasks: docs/obstacles.md, docs/results/).
HAND_CODED: Final = ("repulsion", "lookahead", "baseline", "zero")


def learned_vs_hand_coded(results: dict[str, list[Episode]]) -> dict[str, PairedComparison]:
    """The learned policy's successes against each hand-coded policy's on the same tasks, the strongest first
    (none without a learned policy)."""
    if "ppo" not in results:
        return {}
    learned = [e.success for e in results["ppo"]]
    return {
        name: paired_comparison(learned, [e.success for e in results[name]]) for name in HAND_CODED if name in results
    }


def infeasible_seeds(results: dict[str, list[Episode]]) -> list[int]:
    """Tasks the search planner proved infeasible for any policy (none without the planner)."""
    return [e.seed for e in results.get("search", []) if e.feasible is False]


def task_outcomes(episodes: Sequence[Episode]) -> list[dict[str, Any]]:
    """Per task: seed, success, end reason (``scripts/evaluate.py``'s ``summary.json`` ``tasks``, from which anyone
    can recompute the statistics)."""
    return [{"seed": e.seed, "success": e.success, "end_reason": e.end_reason} for e in episodes]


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
        for other in (name for name in HAND_CODED if name in results):
            won = [p.seed for p, o in zip(ppo, results[other], strict=True) if p.success and not o.success]
            lost = [p.seed for p, o in zip(ppo, results[other], strict=True) if o.success and not p.success]
            higher = sum(p.joint_margin > o.joint_margin for p, o in zip(ppo, results[other], strict=True))
            p_value = sign_test(len(won), len(lost))
            lines.append(
                f"* learned vs {LABELS[other]}: succeeds where it fails on {len(won)} task(s) {won[:10]}, fails where "
                f"it succeeds on {len(lost)} {lost[:10]} (exact sign test p = {p_value:.3g}); higher mean joint "
                f"margin on {higher} of {n} tasks."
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


def success_axis_start(lows: list[float]) -> float:
    """Where the success axis starts: a little below the lowest interval's low end, not at 0, so that the
    few-point differences the comparison is about stay visible."""
    lowest = min(lows)
    return max(0.0, lowest - max(0.01, 0.1 * (1.0 - lowest)))


def make_figure(summary: dict[str, dict[str, Any]], results: dict[str, list[Episode]]) -> Figure:
    """The figure of ``evaluation.png``: success rates with their 95 % Wilson intervals, the paired wins and
    losses against eq. 13, and the per-episode mean joint margins, one row per policy (names on the y axis,
    so long labels never overlap)."""
    names = list(results)
    fig = Figure(figsize=(14, max(8.0, 4.5 + 0.9 * len(names))), layout="constrained")
    FigureCanvasAgg(fig)
    (ax_rate, ax_pair), (ax_margin, ax_scatter) = fig.subplots(2, 2, width_ratios=(3, 2))
    rows = np.arange(len(names))
    _success(ax_rate, summary, names, rows)
    _paired(ax_pair, results, rows)
    _margins(ax_margin, results, rows)
    _scatter(ax_scatter, results)
    n = len(results[names[0]])
    fig.suptitle(f"{n} held-out tasks, the same for every policy", fontsize=13)
    return fig


def _policy_rows(ax: Axes, names: list[str], rows: Any, labelled: bool = True) -> None:
    ax.set_yticks(rows, [textwrap.fill(LABELS[n], 26, break_on_hyphens=False) for n in names] if labelled else [])
    ax.set_ylim(len(names) - 0.4, -0.6)  # first policy on top


def _success(ax: Axes, summary: dict[str, dict[str, Any]], names: list[str], rows: Any) -> None:
    rates = np.array([summary[n]["success_rate"] for n in names])
    lows = np.array([summary[n]["success_ci_low"] for n in names])
    highs = np.array([summary[n]["success_ci_high"] for n in names])
    for row, name, rate, low, high in zip(rows, names, rates, lows, highs, strict=True):
        ax.errorbar(
            rate, row, xerr=[[rate - low], [high - rate]], fmt="o", ms=9, capsize=7, lw=2.5, color=COLOURS[name]
        )
    start = success_axis_start(list(lows))
    ax.set_xlim(start, 1.0 + 0.02 * (1.0 - start))
    for row, rate, low, high in zip(rows, rates, lows, highs, strict=True):
        right = rate > start + 0.75 * (1.0 - start)  # centred text would run past the axis
        ax.annotate(
            f"{rate:.3f} [{low:.3f}, {high:.3f}]",
            (high if right else rate, row),
            xytext=(0, 9),
            textcoords="offset points",
            ha="right" if right else "center",
            va="bottom",
            fontsize=10,
        )
    ax.axvline(1.0, color="black", lw=0.8)
    _policy_rows(ax, names, rows)
    ax.set(
        xlabel=f"success rate (axis from {start:.2f}, not 0)", title="(a) success rate with its 95 % Wilson interval"
    )
    ax.grid(alpha=0.3, axis="x")


def _paired(ax: Axes, results: dict[str, list[Episode]], rows: Any) -> None:
    names = list(results)
    _policy_rows(ax, names, rows, labelled=False)
    ax.set_title("(b) task by task against the eq. 13 baseline")
    paired = paired_with_baseline(results)
    if not paired:
        ax.text(0.5, 0.5, "no eq. 13 baseline in this run", ha="center", va="center", transform=ax.transAxes)
        ax.set_xticks([])
        return
    reach = max(1, *(max(p.wins, p.losses) for p in paired.values()))
    for row, name in zip(rows, names, strict=True):
        if name not in paired:
            ax.text(0, row, " (the reference)", ha="left", va="center", fontsize=10, style="italic")
            continue
        p = paired[name]
        ax.barh(row, p.wins, height=0.55, color="tab:green")
        ax.barh(row, -p.losses, height=0.55, color="tab:red")
        ax.text(
            reach * 1.1,
            row,
            f"+{p.wins} / −{p.losses} vs eq. 13\np = {p.p_value:.2g}",
            ha="left",
            va="center",
            fontsize=10,
        )
    ax.axvline(0, color="black", lw=0.8)
    ax.set_xlim(-reach * 1.05, reach * 2.1)
    ax.set_xticks([t for t in MaxNLocator(5, integer=True).tick_values(-reach, reach) if abs(t) <= reach])
    ax.xaxis.set_major_formatter(FuncFormatter(lambda value, _: f"{abs(value):g}"))
    ax.set_xlabel("tasks lost (red) | won (green); p: exact sign test")
    ax.grid(alpha=0.3, axis="x")


def _margins(ax: Axes, results: dict[str, list[Episode]], rows: Any) -> None:
    names = list(results)
    margins = [np.array([e.joint_margin for e in results[n]]) for n in names]
    parts = ax.violinplot(margins, positions=rows, orientation="horizontal", widths=0.7, showextrema=False)
    for body, name in zip(cast(list[Any], parts["bodies"]), names, strict=True):
        body.set_facecolor(COLOURS[name])
        body.set_alpha(0.35)
    for row, name, m in zip(rows, names, margins, strict=True):
        error = float(m.std(ddof=1) / np.sqrt(m.size)) if m.size > 1 else 0.0
        ax.errorbar(float(m.mean()), row, xerr=error, fmt="D", ms=7, capsize=5, color=COLOURS[name])
        ax.annotate(
            f"mean {m.mean():.3f}",
            (float(m.mean()), row),
            xytext=(0, 7),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=10,
        )
    _policy_rows(ax, names, rows)
    ax.set(
        xlabel="mean joint margin of an episode (1: mid-range, 0: at a limit)",
        title="(c) joint margin over tasks: distribution, mean ± 1 s.e.",
    )
    ax.grid(alpha=0.3, axis="x")


def _short(name: str) -> str:
    return SHORT_LABELS.get(name, LABELS[name])


def _scatter(ax: Axes, results: dict[str, list[Episode]]) -> None:
    names = list(results)
    other = "baseline" if "baseline" in results else names[0]
    mine = names[-1]
    a = np.array([e.joint_margin for e in results[other]])
    b = np.array([e.joint_margin for e in results[mine]])
    success = np.array([e.success for e in results[mine]])
    ax.scatter(a[success], b[success], s=16, color=COLOURS[mine], label=f"{_short(mine)} succeeded")
    ax.scatter(a[~success], b[~success], s=30, marker="x", color="tab:red", label=f"{_short(mine)} failed")
    top = float(max(a.max(), b.max(), 0.1)) * 1.05
    ax.plot([0, top], [0, top], color="black", lw=0.8, ls="--", label="equal")
    ax.set(
        xlim=(0, top),
        ylim=(0, top),
        xlabel=f"{_short(other)}: mean joint margin",
        ylabel=f"{_short(mine)}: mean joint margin",
        title=f"(d) per task: {_short(mine)} against {_short(other)}",
    )
    ax.set_aspect("equal", adjustable="box")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
