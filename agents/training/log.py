"""What ``scripts/train.py`` records while PPO trains: rerun curves, periodic evaluations, checkpoints.

Entities of ``train.rrd`` (timeline ``timesteps``: environment steps so far, all envs together)::

    about                               markdown: the run's settings and how to read the recording, static
    training/episode/{return,success_rate,joint_margin,max_bound_usage,length}
                                        means over the training episodes that ended in each rollout
    training/eval/{success_rate,joint_margin,return}
                                        deterministic policy on the fixed validation seeds
    training/ppo/{policy_gradient_loss,value_loss,entropy_loss,approx_kl,clip_fraction,
                  explained_variance,std,loss}
                                        SB3's logger values of the latest update
    training/speed/steps_per_second     environment steps per wall-clock second of the last rollout
    eval/step_<N>/...                   one evaluation rollout (the first validation seed) after N steps,
                                        as logged by :func:`bfr_gym.recording.log_trajectory` (timeline
                                        ``sim_time``; its 3-D entities also carry ``timesteps`` = N)

The per-episode ``joint_margin`` is the mean over the episode's steps of ``info["joint_margin"]``;
``max_bound_usage`` the largest ``info["bound_usage"]`` of the episode.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from agents.common.cli import rerun_sinks
from agents.common.files import temporary_path, unused_path
from agents.evaluation.rollouts import Episode
from bfr_gym import obstacle_recording, recording

#: Timeline of the training curves: environment steps so far.
STEPS: Final = "timesteps"
#: SB3 logger keys copied to ``training/ppo/<name>``.
PPO_KEYS: Final = (
    "policy_gradient_loss",
    "value_loss",
    "entropy_loss",
    "loss",
    "approx_kl",
    "clip_fraction",
    "explained_variance",
    "std",
)
_EPISODE_CURVES: Final = {
    "return": "training episodes: return",
    "success_rate": "training episodes: success rate",
    "joint_margin": "training episodes: mean joint margin",
    "max_bound_usage": "training episodes: max bound usage",
    "length": "training episodes: length [steps]",
}
_EVAL_CURVES: Final = {
    "success_rate": "evaluation: success rate",
    "joint_margin": "evaluation: mean joint margin",
    "return": "evaluation: return",
}
_COLOURS: Final = ((31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189), (255, 127, 14), (140, 86, 75))
#: Critical fraction ``a`` drawn as reference lines in the joint plots (eq. 13's, 0.9).
CRITICAL_FRACTION: Final = 0.9


def about_text(command: str, settings: dict[str, Any], hyperparameters: str | None) -> str:
    """The recording's ``about`` page (markdown): the command, its settings (JSON-able), the PPO hyper-parameters
    as :func:`agents.training.ppo_config.describe_config` lists them (None: taken from a resumed checkpoint), and how
    to read it."""
    hyper = "(from the checkpoint)" if hyperparameters is None else f"\n```\n{hyperparameters}\n```"
    return (
        "# PPO training run\n\n"
        f"Command: `{command}`\n\n```\n{json.dumps(settings, indent=2)}\n```\n\n"
        f"Hyper-parameters: {hyper}\n\n"
        "## Reading this recording\n\n"
        "* **training curves** (timeline `timesteps`): means over the training episodes that ended in each rollout "
        "(with exploration noise) and the deterministic policy on the fixed validation tasks (`eval`).\n"
        "  Joint margin: mean over an episode's steps of the margin of the joint nearest to its limit "
        "(1 mid-range, 0 at the limit). Bound usage: deviation / bound in the free axes (1 at the bound).\n"
        "* **eval after N steps** tabs: the first validation task, replayed in 3-D. Switch the timeline to "
        "`sim_time` to play it; on `timesteps` the scene shows its final pose and the whole TCP trace.\n"
    )


def eval_prefix(step: int) -> str:
    """Entity prefix of the evaluation rollout logged after ``step`` environment steps."""
    return f"eval/step_{step:09d}"


class TrainingRecorder:
    """The rerun side of a training run: a stream written to a temporary ``.rrd`` beside ``path``.

    Call :meth:`close` once (it flushes, finalises the file and renames it to ``path``); until then ``path``
    keeps whatever it had. With ``spawn`` the data also goes to a viewer started here.
    """

    def __init__(self, path: Path, app_id: str, about: str, spawn: bool = False) -> None:
        self.path = path
        self.tmp = temporary_path(path)
        self.eval_steps: list[int] = []
        self.stream = rr.RecordingStream(app_id)
        self.stream.set_sinks(*rerun_sinks(self.tmp, spawn), default_blueprint=self.blueprint())
        self.stream.log("about", rr.TextDocument(about, media_type=rr.MediaType.MARKDOWN), static=True)
        for name, label in _EPISODE_CURVES.items():
            self._style(f"training/episode/{name}", label, 0)
        for name, label in _EVAL_CURVES.items():
            self._style(f"training/eval/{name}", label, 1)
        for k, name in enumerate(PPO_KEYS):
            self._style(f"training/ppo/{name}", name, k)
        self._style("training/speed/steps_per_second", "env steps / s", 2)
        self.closed = False

    def _style(self, entity: str, name: str, colour: int) -> None:
        style = rr.SeriesLines(names=[name], colors=[_COLOURS[colour % len(_COLOURS)]], widths=[2.0])
        self.stream.log(entity, style, static=True)

    def _at(self, step: int) -> None:
        self.stream.reset_time()
        self.stream.set_time(STEPS, sequence=int(step))

    def log_scalars(self, step: int, values: dict[str, float]) -> None:
        """Log ``{entity: value}`` at ``step`` (non-finite values are skipped)."""
        self._at(step)
        for entity, value in values.items():
            if np.isfinite(value):
                self.stream.log(entity, rr.Scalars([float(value)]))

    def log_evaluation(self, step: int, episodes: Sequence[Episode], kinematics: Any) -> None:
        """Curves of an evaluation and, in 3-D, its first episode (which must carry its trajectory)."""
        self.log_scalars(
            step,
            {
                "training/eval/success_rate": float(np.mean([e.success for e in episodes])),
                "training/eval/joint_margin": float(np.mean([e.joint_margin for e in episodes])),
                "training/eval/return": float(np.mean([e.episode_return for e in episodes])),
            },
        )
        shown = episodes[0]
        if shown.trajectory is None:
            return
        self._at(step)  # the 3-D frames carry this step too: the timesteps timeline shows the final pose
        recording.log_trajectory(
            eval_prefix(step),
            shown.trajectory,
            kinematics,
            free_axes=shown.free_axes,
            path_points=shown.path_points,
            task_frame=shown.task_frame,
            critical_fraction=CRITICAL_FRACTION,
            recording=self.stream,
        )
        if shown.trajectory.clearance is not None:
            obstacle_recording.log_obstacles(
                eval_prefix(step),
                shown.obstacles,
                shown.trajectory.time,
                shown.trajectory.clearance,
                recording=self.stream,
            )
        self.eval_steps.append(step)
        self.stream.send_blueprint(self.blueprint())

    def blueprint(self) -> rrb.Blueprint:
        """Training curves first, then one tab per logged evaluation, the newest first."""
        curves = rrb.Grid(
            rrb.TimeSeriesView(
                name="success rate",
                contents=["/training/episode/success_rate", "/training/eval/success_rate"],
                axis_y=rrb.ScalarAxis(range=(-0.05, 1.05)),
            ),
            rrb.TimeSeriesView(name="episode return", contents=["/training/episode/return", "/training/eval/return"]),
            rrb.TimeSeriesView(
                name="mean joint margin (1: mid-range, 0: at a limit)",
                contents=["/training/episode/joint_margin", "/training/eval/joint_margin"],
            ),
            rrb.TimeSeriesView(
                name="max bound usage (1: at a bound)",
                contents=["/training/episode/max_bound_usage"],
            ),
            rrb.TimeSeriesView(
                name="PPO losses",
                contents=[f"/training/ppo/{k}" for k in ("policy_gradient_loss", "value_loss", "entropy_loss")],
            ),
            rrb.TimeSeriesView(
                name="PPO diagnostics",
                contents=[f"/training/ppo/{k}" for k in ("approx_kl", "clip_fraction", "explained_variance", "std")],
            ),
            rrb.TimeSeriesView(name="episode length [steps]", contents=["/training/episode/length"]),
            rrb.TimeSeriesView(name="speed", contents=["/training/speed/steps_per_second"]),
            rrb.TextDocumentView(origin="/about", name="about this run"),
            grid_columns=3,
            name="training curves",
        )
        tabs = [
            recording.trajectory_view(eval_prefix(step), f"eval after {step:,} steps")
            for step in reversed(self.eval_steps)
        ]
        return rrb.Blueprint(
            rrb.Tabs(curves, *tabs),
            rrb.BlueprintPanel(state="collapsed"),
            rrb.SelectionPanel(state="collapsed"),
            rrb.TimePanel(state="collapsed", timeline=STEPS),
        )

    def close(self, keep_previous_as: Path | None = None) -> None:
        """Flush and finalise the recording and move it to ``path`` (idempotent).

        Args:
            keep_previous_as: Where an existing file at ``path`` goes first (``_2``, ``_3``, ... appended if
                that name is taken, so an earlier kept file stays); ``None`` replaces it.
        """
        if self.closed:
            return
        self.closed = True
        self.stream.flush()
        self.stream.disconnect()  # finalises the file sink
        if keep_previous_as is not None and self.path.exists():
            self.path.replace(unused_path(keep_previous_as))
        self.tmp.replace(self.path)
