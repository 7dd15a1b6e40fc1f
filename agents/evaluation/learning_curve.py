"""The learning-curve figure of the docs (docs/learning_curve.png): validation success against training steps, one
line per training seed, with the hand-coded references as horizontal lines.

It reads the ``evaluations`` list that ``scripts/train.py`` writes into each run's ``summary.json`` (every
periodic evaluation on the same validation tasks), so the figure is redrawn from the runs themselves:

    python -m agents.evaluation.learning_curve runs/seed0 runs/seed1 runs/seed2 --out docs/learning_curve.png
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Final

#: Success of the references on the first 300 validation tasks of RandomLine-v3 (seeds 5,000,000-5,000,299),
#: measured with agents.evaluation.rollouts.run_episode: eq. 13 286/300, the lookahead policy 289/300, and the search
#: planner's reachable 298/300 (eq. 13's successes plus the 12 of its 14 failures the planner solved).
REFERENCES_300: Final = {"eq. 13": 286 / 300, "lookahead (not learned)": 289 / 300, "search planner": 298 / 300}


def read_curve(run: Path) -> tuple[int, list[int], list[float]]:
    """(seed, steps, validation success rates) of one ``train.py`` output folder."""
    summary = json.loads((run / "summary.json").read_text())
    evaluations = summary.get("evaluations") or []
    if not evaluations:
        raise ValueError(f"{run}/summary.json has no evaluations (a train.py run with --eval-every)")
    return (
        int(summary["seed"]),
        [int(e["timesteps"]) for e in evaluations],
        [float(e["success_rate"]) for e in evaluations],
    )


def draw(runs: Sequence[Path], out: Path, start: float | None = None) -> None:
    """Write the figure for ``runs`` to ``out`` (PNG); ``start``: the success at step 0 (the prior), if known."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for k, run in enumerate(runs):
        seed, steps, rates = read_curve(run)
        if start is not None:
            steps, rates = [0, *steps], [start, *rates]
        colour = ("tab:orange", "tab:red", "tab:brown", "tab:pink")[k % 4]
        ax.plot(steps, rates, marker="o", color=colour, label=f"PPO, training seed {seed}")
    styles = {"eq. 13": "tab:blue", "lookahead (not learned)": "tab:purple", "search planner": "tab:green"}
    for name, value in REFERENCES_300.items():
        ax.axhline(value, linestyle="--", color=styles[name], label=f"{name}: {value:.3f}")
    ax.set_xlabel("training steps")
    ax.set_ylabel("success on 300 validation tasks")
    ax.set_ylim(0.9, 1.0)
    ax.set_xlim(left=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m agents.evaluation.learning_curve", description=__doc__.splitlines()[0]
    )
    parser.add_argument("runs", type=Path, nargs="+", help="train.py output folders")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--start", type=float, default=None, help="success at step 0, drawn as the first point")
    args = parser.parse_args(argv)
    draw(args.runs, args.out, args.start)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
