"""The stable-baselines3 callback that feeds the training recorder: curves per rollout, evaluations, checkpoints."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agents.evaluation.rollouts import run_episode
from agents.training.log import PPO_KEYS, TrainingRecorder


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
