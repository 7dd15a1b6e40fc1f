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
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import gymnasium as gym
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from stable_baselines3.common.callbacks import BaseCallback

from agents.cli import rerun_sinks
from agents.evaluation import Episode, run_episode
from agents.files import temporary_path, unused_path
from bfr_gym import recording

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
    as :func:`agents.ppo.describe_config` lists them (None: taken from a resumed checkpoint), and how to read it."""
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


@dataclass
class _EpisodeStats:
    """Running sums of one env's current episode."""

    margin_sum: float = 0.0
    steps: int = 0
    max_usage: float = 0.0


@dataclass
class _Finished:
    """Episodes that ended during the current rollout."""

    returns: list[float] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)
    successes: list[float] = field(default_factory=list)
    margins: list[float] = field(default_factory=list)
    usages: list[float] = field(default_factory=list)

    def clear(self) -> None:
        for values in (self.returns, self.lengths, self.successes, self.margins, self.usages):
            values.clear()


class TrainingCallback(BaseCallback):
    """Curves to rerun after every rollout, an evaluation every ``eval_every`` steps, a checkpoint every
    ``checkpoint_every`` steps.

    Args:
        recorder: Where the curves and evaluation rollouts go.
        eval_env: A single env (``gymnasium.make``) for the evaluations.
        eval_seeds: Fixed seeds of the evaluation tasks.
        eval_every: Evaluate once at least this many steps passed since the last evaluation (0: never).
        checkpoint_every: Likewise for checkpoints (0: never).
        save_checkpoint: Called with the step count; writes a checkpoint.
        report: Where progress lines go (``print``).
        save_best: Called with the step count after an evaluation that beats every earlier one (higher success
            rate, or the same with a higher mean joint margin); writes the best model.
        best: (success rate, mean joint margin, step) to beat from an earlier run on the same validation tasks
            (``None``: the first evaluation is the best so far).
        should_stop: Polled at every step and between evaluation episodes: true ends training at that step
            (``learn`` returns) and abandons an evaluation under way. (A stop raised by a signal handler inside
            compiled code, numba's or MuJoCo's, would surface as ``SystemError`` instead.)
    """

    def __init__(
        self,
        recorder: TrainingRecorder,
        eval_env: gym.Env[Any, Any],
        eval_seeds: Sequence[int],
        eval_every: int,
        checkpoint_every: int,
        save_checkpoint: Callable[[int], object],
        report: Callable[[str], None] = print,
        save_best: Callable[[int], object] | None = None,
        best: tuple[float, float, int] | None = None,
        should_stop: Callable[[], bool] = lambda: False,
    ) -> None:
        super().__init__()
        self.recorder, self.eval_env, self.eval_seeds = recorder, eval_env, list(eval_seeds)
        self.eval_every, self.checkpoint_every = eval_every, checkpoint_every
        self.save_checkpoint, self.report, self.save_best = save_checkpoint, report, save_best
        self.should_stop = should_stop
        #: (success rate, mean joint margin, step) of the best evaluation so far, or None.
        self.best = best
        self.finished = _Finished()
        self.current: list[_EpisodeStats] = []
        self.last_eval_step = self.last_checkpoint_step = 0
        self.rollout_start = (0, time.perf_counter())
        self.last_eval_success_rate: float | None = None
        #: Every evaluation of this run: (step, success rate, mean joint margin), for learning curves.
        self.history: list[tuple[int, float, float]] = []

    def _on_training_start(self) -> None:
        self.current = [_EpisodeStats() for _ in range(self.training_env.num_envs)]
        self.last_eval_step = self.last_checkpoint_step = self.num_timesteps

    def _on_rollout_start(self) -> None:
        self.rollout_start = (self.num_timesteps, time.perf_counter())

    def _on_step(self) -> bool:
        infos: list[dict[str, Any]] = self.locals["infos"]
        dones = self.locals["dones"]
        for i, (info, done) in enumerate(zip(infos, dones, strict=True)):
            stats = self.current[i]
            stats.margin_sum += float(info["joint_margin"])
            stats.steps += 1
            stats.max_usage = max(stats.max_usage, float(info["bound_usage"]))
            if done:
                episode = info.get("episode", {})
                self.finished.returns.append(float(episode.get("r", np.nan)))
                self.finished.lengths.append(int(episode.get("l", stats.steps)))
                self.finished.successes.append(float(bool(info.get("is_success", False))))
                self.finished.margins.append(stats.margin_sum / stats.steps)
                self.finished.usages.append(stats.max_usage)
                self.current[i] = _EpisodeStats()
        return not self.should_stop()

    def _on_rollout_end(self) -> None:
        step = self.num_timesteps
        start_step, start_time = self.rollout_start
        values = {
            f"training/ppo/{key}": float(self.model.logger.name_to_value[f"train/{key}"])
            for key in PPO_KEYS
            if f"train/{key}" in self.model.logger.name_to_value
        }
        elapsed = time.perf_counter() - start_time
        if elapsed > 0:
            values["training/speed/steps_per_second"] = (step - start_step) / elapsed
        done = self.finished
        if done.lengths:
            values.update(
                {
                    "training/episode/return": float(np.nanmean(done.returns)),
                    "training/episode/success_rate": float(np.mean(done.successes)),
                    "training/episode/joint_margin": float(np.mean(done.margins)),
                    "training/episode/max_bound_usage": float(np.mean(done.usages)),
                    "training/episode/length": float(np.mean(done.lengths)),
                }
            )
        self.recorder.log_scalars(step, values)
        done.clear()
        if self.eval_every and step - self.last_eval_step >= self.eval_every:
            self.evaluate()
        if self.checkpoint_every and step - self.last_checkpoint_step >= self.checkpoint_every:
            self.save_checkpoint(step)
            self.last_checkpoint_step = step

    def evaluate(self) -> float | None:
        """Run the deterministic policy on the evaluation seeds, print and log the result; the success rate
        (``None``: abandoned when ``should_stop``)."""
        step = self.num_timesteps
        start = time.perf_counter()
        episodes = []
        for k, seed in enumerate(self.eval_seeds):
            if self.should_stop():
                self.report(f"[eval @ {step:,} steps] abandoned after {k} of {len(self.eval_seeds)} tasks")
                return None
            episodes.append(run_episode(self.eval_env, self.model, seed, record=k == 0))
        rate = float(np.mean([e.success for e in episodes]))
        margin = float(np.mean([e.joint_margin for e in episodes]))
        self.recorder.log_evaluation(step, episodes, self.eval_env.unwrapped.kinematics)  # type: ignore[attr-defined]
        self.report(
            f"[eval @ {step:,} steps] success rate {rate:.3f} on {len(episodes)} validation tasks, mean joint margin "
            f"{margin:.3f}, violations {sum(e.violations for e in episodes)} ({time.perf_counter() - start:.1f} s)"
        )
        self.last_eval_step = step
        self.last_eval_success_rate = rate
        self.history.append((step, rate, margin))
        self.consider_best(step, rate, margin)
        return rate

    def consider_best(self, step: int, rate: float, margin: float) -> None:
        """Keep (and save) the evaluation at ``step`` if it beats the best so far: a higher success rate, or
        the same with a higher mean joint margin."""
        if self.best is None or (rate, margin) > self.best[:2]:
            self.best = (rate, margin, step)
            if self.save_best is not None:
                self.save_best(step)
