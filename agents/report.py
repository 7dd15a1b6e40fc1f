"""The reports of ``scripts/evaluate.py``: the comparison table in Markdown and the evaluation figure, from
the episodes of every policy on the same tasks (:mod:`agents.evaluation`)."""

from __future__ import annotations

from typing import Any, Final, cast

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from agents.evaluation import Episode
from agents.statistics import PairedComparison, paired_comparison

LABELS: Final = {
    "zero": "zero (q̇_n = 0)",
    "baseline": "eq. 13 baseline",
    "lookahead": "eq. 13 + lookahead (model-based, not learned)",
    "ppo": "learned (PPO)",
    "search": "search planner (upper bound, sees the simulator)",
}
COLOURS: Final = {
    "zero": "tab:gray", "baseline": "tab:blue", "lookahead": "tab:purple", "ppo": "tab:orange", "search": "tab:green"
}  # fmt: skip
RGB: Final = {
    "zero": (128, 128, 128), "baseline": (31, 119, 180), "lookahead": (148, 103, 189), "ppo": (255, 127, 14),
    "search": (44, 160, 44),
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
