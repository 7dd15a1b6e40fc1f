"""Reproduce the case study of Žlajpah & Petrič (2019), Section 5: Figs. 1-3, a rerun recording and a summary.

The three scenarios of :mod:`bfr_gym.case_study` run on the kinematic plant (1 kHz):

* ``none``: standard control, eq. (5) with the joint-limit avoidance of eq. (13); the paper's Fig. 1
  shows q4 reaching its limit and the task being aborted.
* ``ry``: rotation about y is free within ``min(2 ||p(s) - p(1)||, 0.4) rad`` (Fig. 2); the task completes.
* ``full``: x, z, rx, ry, rz are free within ``min(2 ||p(s) - p(1)||, [0.1 m, 0.05 m, 0.2, 0.4, 0.6 rad])``
  (Fig. 3); the task completes.

Outputs in ``--out``: ``fig1.png``, ``fig2.png``, ``fig3.png`` (matplotlib), ``paper.rrd`` (rerun, all three
scenarios under ``paper/<scenario>``) and ``summary.json``. Each file is written to a temporary name and
renamed into place, so an interrupted run never leaves a half-written file (the next run clears the temporary
files of one killed outright). The exit status is 0 when every
scenario has the paper's outcome and 1 otherwise.

    .venv/bin/python scripts/reproduce_paper.py --out runs/paper
    rerun runs/paper/paper.rrd      # to look at the recording
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import rerun as rr
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.gridspec import SubplotSpec

from agents.common.files import remove_stale_temporaries, write_atomically, write_json
from bfr_gym import case_study, recording
from bfr_gym.control.region import AXIS_NAMES
from bfr_gym.control.rollout import Rollout, run_kinematic

APP_ID: Final = "bfr_gym_reproduce_paper"
#: Figure number and the paper's caption per scenario.
FIGURES: Final = {
    "none": (1, "moving along a straight line without exploiting bounded functional redundancy"),
    "ry": (2, "exploiting bounded functional redundancy (rotation around y-axis)"),
    "full": (3, "exploiting bounded functional redundancy (x, z and rotation around all axes)"),
}
#: The paper's outcome per scenario: (completed, aborted joint, 1-based).
PAPER_OUTCOME: Final[dict[str, tuple[bool, int | None]]] = {
    "none": (False, 4),
    "ry": (True, None),
    "full": (True, None),
}
#: Robot snapshots drawn in the 3-D panels, as fractions of the run.
SNAPSHOTS: Final = (0.0, 0.25, 0.5, 0.75, 1.0)


@dataclass(frozen=True)
class Result:
    """One scenario's set-up, run and wall-clock time [s]."""

    case: case_study.CaseStudy
    rollout: Rollout
    seconds: float

    @property
    def free_axes(self) -> tuple[str, ...]:
        return self.case.controller.region.axes

    @property
    def outcome(self) -> str:
        r = self.rollout
        if r.completed:
            return "completed"
        if r.aborted_joint is not None:
            return f"aborted: q{r.aborted_joint} reached its limit at t = {r.abort_time:.3f} s"
        return "not completed (goal not reached)"

    @property
    def as_in_paper(self) -> bool:
        return (self.rollout.completed, self.rollout.aborted_joint) == PAPER_OUTCOME[self.case.scenario]


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="reproduce_paper.py",
        description=(
            "Run the three scenarios of Section 5 of Žlajpah & Petrič (2019), 'Bounded self-motion of functional "
            "redundant robots' (none: standard control; ry: rotation about y free; full: x, z, rx, ry, rz free), "
            "and write fig1.png, fig2.png, fig3.png, paper.rrd (rerun) and summary.json."
        ),
        epilog="Exit status: 0 when every scenario has the paper's outcome, 1 otherwise.",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("runs/paper"),
        metavar="DIR",
        help="output directory, created if missing; existing files of the same names are replaced "
        "(default: %(default)s)",
    )
    return parser.parse_args(argv)


# -- running ---------------------------------------------------------------------------------------------


def run_scenario(scenario: str) -> Result:
    """Build and run one scenario on the kinematic plant."""
    start = time.perf_counter()
    case = case_study.build(scenario)
    rollout = run_kinematic(case.controller, case.q0, case.policy)
    return Result(case, rollout, time.perf_counter() - start)


def scenario_summary(result: Result) -> dict[str, Any]:
    r = result.rollout
    return {
        "completed": bool(r.completed),
        "aborted_joint": None if r.aborted_joint is None else int(r.aborted_joint),
        "abort_time": None if r.abort_time is None else float(r.abort_time),
        "max_violation": float(r.max_violation),
        "max_abs_deviation": [float(v) for v in np.abs(r.deviation).max(axis=0)],
        "final_position_error": float(r.final_position_error),
        "final_orientation_error": float(r.final_orientation_error),
    }


# -- writing files atomically -----------------------------------------------------------------------------


def write_summary(path: Path, results: dict[str, Result]) -> None:
    summary = {
        "tool_length": float(case_study.TOOL_LENGTH),
        "q0": [float(v) for v in results["none"].case.q0],
        "scenarios": {name: scenario_summary(result) for name, result in results.items()},
    }
    write_json(path, summary)


def write_recording(path: Path, results: dict[str, Result]) -> None:
    """All scenarios in one rerun recording, under ``paper/<scenario>``, with a viewer layout."""
    prefixes = [f"paper/{name}" for name in results]
    titles = [f"Fig. {FIGURES[name][0]}: {name}" for name in results]
    line = np.array([case_study.P1, case_study.P2])

    def write(tmp: Path) -> None:
        with rr.RecordingStream(APP_ID) as stream:
            stream.save(tmp, default_blueprint=recording.blueprint(prefixes, titles))
            for prefix, result in zip(prefixes, results.values(), strict=True):
                controller = result.case.controller
                recording.log_trajectory(
                    prefix,
                    result.rollout,
                    controller.kinematics,
                    free_axes=result.free_axes,
                    path_points=line,
                    task_frame=controller.region.frame(0.0),  # constant (world axes) in the case study
                    critical_fraction=case_study.CRITICAL_FRACTION,
                    recording=stream,
                )

    write_atomically(path, write)


# -- figures ---------------------------------------------------------------------------------------------


def plot_path_3d(ax: Any, result: Result) -> None:
    """(a): desired line, TCP trace and the arm at a few instants; ``ax`` is an ``Axes3D`` (untyped)."""
    r, kinematics = result.rollout, result.case.controller.kinematics
    for k, fraction in enumerate(SNAPSHOTS):
        row = round(fraction * (len(r.time) - 1))
        points = recording.link_points(kinematics, r.q[row])
        shade = 0.75 - 0.55 * k / (len(SNAPSHOTS) - 1)
        label = "arm at 0, ¼, ½, ¾ and the end of the run" if k == len(SNAPSHOTS) - 1 else None
        ax.plot(*points.T, "-o", color=(shade, shade, shade), lw=2.0, ms=3, label=label)
    line = np.array([case_study.P1, case_study.P2])
    ax.plot(*line.T, "--", color="tab:blue", lw=2.0, label="desired line P1 → P2")
    ax.plot(*r.tcp_position.T, "-", color="tab:red", lw=1.5, label="TCP trace")
    ax.scatter(*line.T, color="tab:blue", s=25)
    for name, point in (("P1", case_study.P1), ("P2", case_study.P2)):
        ax.text(point[0], point[1], point[2] + 0.04, name, color="tab:blue")
    if r.aborted_joint is not None:
        ax.scatter(*r.tcp_position[-1], color="black", marker="x", s=60, label="abort")
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title="(a) 3-D path tracking")
    ax.set(xlim=(-0.3, 0.7), ylim=(-0.6, 0.6), zlim=(0.0, 1.1))
    ax.set_box_aspect((1.0, 1.2, 1.1))
    ax.view_init(elev=22, azim=-35)
    ax.legend(loc="upper left", fontsize=8)


def plot_joints(ax: Axes, result: Result) -> None:
    """(b): q_i / q_i,max with the limits (+-1) and the critical fraction (+-a)."""
    r = result.rollout
    q_max = result.case.controller.upper_limits
    a = case_study.CRITICAL_FRACTION
    for i in range(7):
        ax.plot(r.time, r.q[:, i] / q_max[i], lw=1.5, label=f"q{i + 1}")
    for level in (1.0, -1.0):
        ax.axhline(level, color="black", lw=1.0)
        ax.axhline(level * a, color="black", lw=0.8, ls="--")
    ax.text(0.02, a, f"±a = ±{a:g}", va="bottom", ha="left", fontsize=8)
    ax.text(0.02, 1.0, "±1: limits", va="bottom", ha="left", fontsize=8)
    if r.abort_time is not None:
        ax.axvline(r.abort_time, color="black", ls=":", lw=1.0)
        ax.annotate(
            f"q{r.aborted_joint} at its limit:\ntask aborted at {r.abort_time:.2f} s",
            xy=(r.abort_time, 1.0),
            xytext=(0.55, 0.3),
            textcoords="axes fraction",
            fontsize=8,
            bbox={"boxstyle": "round", "fc": "white", "ec": "0.6"},
            arrowprops={"arrowstyle": "->", "lw": 0.8},
        )
    ax.set(xlabel="t [s]", ylabel="q_i / q_i,max", title="(b) normalised joint positions", ylim=(-1.1, 1.1))
    ax.set_xlim(0.0, max(float(r.time[-1]), 1.0))
    ax.legend(loc="lower left", ncol=4, fontsize=8)
    ax.grid(alpha=0.3)


def stacked_axes(fig: Figure, spec: SubplotSpec, rows: int) -> list[Axes]:
    """``rows`` axes stacked in ``spec``, sharing the time axis."""
    grid = spec.subgridspec(rows, 1, hspace=0.12)
    first = fig.add_subplot(grid[0, 0])
    axes = [first, *(fig.add_subplot(grid[i, 0], sharex=first) for i in range(1, rows))]
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    return axes


def plot_deviations(fig: Figure, spec: SubplotSpec, result: Result) -> None:
    """(c): deviation in each free direction against its bounds; without free directions, the tracking error."""
    r = result.rollout
    free = [AXIS_NAMES.index(a) for a in result.free_axes]
    if not free:
        top, bottom = stacked_axes(fig, spec, 2)
        top.semilogy(r.time, np.linalg.norm(r.deviation[:, :3], axis=1), color="tab:red")
        bottom.semilogy(r.time, np.linalg.norm(r.deviation[:, 3:], axis=1), color="tab:purple")
        top.set(ylabel="|p - p_d| [m]", title="(c) no free directions (bounds 0): tracking error")
        bottom.set(ylabel="|orientation error| [rad]", xlabel="t [s]")
        if r.aborted_joint is not None:
            top.annotate(
                f"last row: q{r.aborted_joint} stopped at its limit",
                xy=(r.time[-1], np.linalg.norm(r.deviation[-1, :3])),
                xytext=(0.25, 0.85),
                textcoords="axes fraction",
                fontsize=8,
                arrowprops={"arrowstyle": "->", "lw": 0.8},
            )
        for ax in (top, bottom):
            ax.grid(alpha=0.3, which="both")
        return
    axes = stacked_axes(fig, spec, len(free))
    for ax, i in zip(axes, free, strict=True):
        unit = "m" if i < 3 else "rad"
        ax.fill_between(r.time, r.bound_lower[:, i], r.bound_upper[:, i], color="tab:purple", alpha=0.15, lw=0)
        ax.plot(r.time, r.bound_upper[:, i], color="tab:purple", lw=0.8, label="bounds")
        ax.plot(r.time, r.bound_lower[:, i], color="tab:purple", lw=0.8)
        ax.plot(r.time, r.deviation[:, i], color="tab:green", lw=1.5, label="deviation")
        ax.set_ylabel(f"{AXIS_NAMES[i]} [{unit}]")
        ax.grid(alpha=0.3)
    axes[0].set_title("(c) deviations in the free directions and their bounds")
    axes[0].legend(loc="lower left", fontsize=8, ncol=2)
    axes[-1].set_xlabel("t [s]")


def make_figure(result: Result) -> Figure:
    number, caption = FIGURES[result.case.scenario]
    fig = Figure(figsize=(18, 6.2), layout="constrained")
    FigureCanvasAgg(fig)  # attaches itself to fig: PNG through Agg, no pyplot state
    grid = fig.add_gridspec(1, 3, width_ratios=(1.1, 1.0, 1.0))
    plot_path_3d(fig.add_subplot(grid[0, 0], projection="3d"), result)
    plot_joints(fig.add_subplot(grid[0, 1]), result)
    plot_deviations(fig, grid[0, 2], result)
    fig.suptitle(
        f"Fig. {number}: KUKA LWR4+ {caption}; Kp = {case_study.KP:g}, a = {case_study.CRITICAL_FRACTION:g}"
        f" — {result.outcome}",
        fontsize=13,
    )
    return fig


def write_figure(path: Path, result: Result) -> None:
    fig = make_figure(result)
    write_atomically(path, lambda tmp: fig.savefig(tmp, format="png", dpi=100))


# -- report ----------------------------------------------------------------------------------------------


def print_table(results: dict[str, Result]) -> None:
    header = (
        f"{'scenario':<8} {'free axes':<18} {'outcome':<46} {'max violation':>13} "
        f"{'final |dp| [m]':>14} {'final |dr| [rad]':>16} {'paper':>6}"
    )
    print(header)
    print("-" * len(header))
    for name, result in results.items():
        r = result.rollout
        axes = ", ".join(result.free_axes) or "-"
        print(
            f"{name:<8} {axes:<18} {result.outcome:<46} {r.max_violation:>13.2e} "
            f"{r.final_position_error:>14.2e} {r.final_orientation_error:>16.2e} "
            f"{'same' if result.as_in_paper else 'DIFFERS':>6}"
        )


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    for leftover in remove_stale_temporaries(out):
        print(leftover, flush=True)
    start = time.perf_counter()

    results: dict[str, Result] = {}
    for k, scenario in enumerate(case_study.SCENARIOS, start=1):
        result = run_scenario(scenario)
        results[scenario] = result
        print(f"[{k}/{len(case_study.SCENARIOS)}] {scenario:<4}: {result.outcome} ({result.seconds:.1f} s)", flush=True)

    for name, result in results.items():
        write_figure(out / f"fig{FIGURES[name][0]}.png", result)
    write_recording(out / "paper.rrd", results)
    write_summary(out / "summary.json", results)

    print()
    print_table(results)
    print(
        f"\nwrote fig1.png, fig2.png, fig3.png, paper.rrd, summary.json to {out} in {time.perf_counter() - start:.1f} s"
    )
    if not all(result.as_in_paper for result in results.values()):
        print("some outcomes differ from the paper's (column 'paper')")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
