"""One sweep trial on a Ray worker: ``scripts/train.py`` into the trial's run folder, then its summary as the
trial's result (``scripts/sweep.py`` schedules these with Ray Tune).

The training runs as a child process (``python scripts/train.py ...``), not as a call in the worker: train.py
installs Ctrl-C/SIGTERM handlers, which only the main thread may, and leaves them set; a process of its own
gives every trial train.py's guarantees. :meth:`TrainTrial.step` waits for the child only a moment at a time,
so Tune's ``stop`` (a stopped or interrupted sweep) gets through: it sends the child SIGTERM, and train.py saves
a checkpoint, ``model.zip`` and a closed ``train.rrd`` before it exits. Should the worker die instead, Linux
sends the child SIGTERM too (``PR_SET_PDEATHSIG``). Importing this module imports Ray (``bfr_gym`` never does).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any, Final

import ray
from ray import tune
from ray.tune.experiment import Trial

from agents.common.files import unused_path
from agents.sweep.search import TrialResult, read_trial, trial_name

#: Lines of a failed child's output kept for the trial's error message.
TAIL_LINES: Final = 40
#: ``prctl`` option: the signal a child gets when the thread that started it ends.
PR_SET_PDEATHSIG: Final = 1
#: How long one :meth:`TrainTrial.step` waits for the child [s]: how soon a stop request is seen.
POLL_S: Final = 1.0
#: How long a stopped child may take to save its work before it is killed [s] (Tune waits 5 s in all).
SAVE_WAIT_S: Final = 4.0


def train_argv(settings: dict[str, Any], spec: dict[str, Any], out: Path) -> list[str]:
    """scripts/train.py's command line for one trial (``spec``: config index, seed, hyperparams)."""
    return [
        "--out", str(out), "--seed", str(spec["seed"]), "--timesteps", str(settings["timesteps"]),
        "--hyperparams", json.dumps(spec["hyperparams"]), "--env", settings["env"],
        "--env-kwargs", json.dumps(settings["env_kwargs"]), "--n-envs", str(settings["n_envs"]),
        "--eval-every", str(settings["eval_every"]), "--eval-episodes", str(settings["eval_episodes"]),
        "--checkpoint-every", str(settings["checkpoint_every"]), "--device", settings["device"], "--no-progress-bar",
    ]  # fmt: skip


def thread_limits(cpus: int) -> dict[str, str]:
    """Environment for a trial's child: torch (through OMP_NUM_THREADS, which train.py honours), BLAS and
    numba use at most the trial's CPUs, so trials side by side do not oversubscribe the cores."""
    value = str(max(1, cpus))
    names = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS")
    return dict.fromkeys(names, value)


def _die_with_parent() -> Callable[[], None] | None:
    """A ``preexec_fn`` that asks Linux to send the child SIGTERM when its parent ends (None elsewhere)."""
    if not sys.platform.startswith("linux"):
        return None
    prctl = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True).prctl  # resolved before the fork

    def preexec() -> None:
        prctl(PR_SET_PDEATHSIG, signal.SIGTERM)

    return preexec


class Child:
    """A child process whose output lines are printed with ``prefix`` as they come (Ray shows a worker's
    prints on the driver: the sweep's progress) and whose last lines are kept."""

    def __init__(self, command: list[str], prefix: str, env: dict[str, str]) -> None:
        self.tail: deque[str] = deque(maxlen=TAIL_LINES)
        self.process = subprocess.Popen(
            command,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
            preexec_fn=_die_with_parent(),  # only a resolved libc call runs between fork and exec
        )
        self.prefix = prefix
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.tail.append(line.rstrip("\n"))
            print(f"[{self.prefix}] {line}", end="", flush=True)

    def wait(self, timeout: float) -> int | None:
        """The exit status, or None if still running after ``timeout`` seconds."""
        try:
            status = self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            return None
        self.reader.join(timeout=5.0)
        return status

    def stop(self) -> None:
        """SIGTERM (train.py saves its work and exits), SIGKILL if that takes longer than :data:`SAVE_WAIT_S`."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(SAVE_WAIT_S)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


class TrainTrial(tune.Trainable):  # type: ignore[misc]
    """Tune's trainable: ``config["trial"]`` is the trial (config index, seed, hyperparams), ``settings`` what
    every trial shares (scripts/sweep.py, through ``tune.with_parameters``). Each :meth:`step` waits up to
    :data:`POLL_S` for train.py; the last reports the run's summary and ``node_id``, the Ray node the trial ran on
    (Tune's own ``node_ip`` and ``hostname`` are the same for every node of one machine). Raises if train.py
    failed."""

    def setup(self, config: dict[str, Any], settings: dict[str, Any]) -> None:  # type: ignore[override]  # with_parameters
        self.spec = config["trial"]
        self.name = trial_name(self.spec["config"], self.spec["seed"])
        self.out = Path(settings["runs"]) / self.name
        if self.out.exists():  # a run this trial began before the sweep was stopped: kept, not overwritten
            kept = unused_path(self.out.with_name(f"{self.name}_stopped"))
            self.out.rename(kept)
            print(f"[{self.name}] kept the folder of its stopped run as {kept}", flush=True)
        env = dict(os.environ, **thread_limits(int(settings["cpus_per_trial"])))
        command = [sys.executable, settings["train_script"], *train_argv(settings, self.spec, self.out)]
        self.started = time.monotonic()
        self.child = Child(command, self.name, env)

    def step(self) -> dict[str, Any]:
        status = self.child.wait(POLL_S)
        if status is None:
            return {"running_s": round(time.monotonic() - self.started, 1)}
        if status != 0:
            tail = "\n".join(self.child.tail)
            raise RuntimeError(f"scripts/train.py for {self.name} exited with status {status}; its last lines:\n{tail}")
        result = read_trial(self.out, self.spec["config"], self.spec["seed"])
        return dict(result.__dict__, trial=self.name, node_id=ray.get_runtime_context().get_node_id(), done=True)

    def cleanup(self) -> None:
        self.child.stop()


def result_of(metrics: dict[str, Any]) -> TrialResult | None:
    """The :class:`TrialResult` a finished trial reported (Tune adds keys of its own), or None."""
    names = TrialResult.__dataclass_fields__
    if not set(names) <= set(metrics):
        return None
    return TrialResult(**{k: metrics[k] for k in names})


class Progress(tune.Callback):  # type: ignore[misc]
    """One line on the driver per finished or failed trial, with the count so far."""

    def __init__(self, total: int) -> None:
        self.total = total

    def _done(self, trials: list[Trial]) -> int:
        return sum(t.status == Trial.TERMINATED for t in trials) + 1  # the trial being reported is not yet

    def on_trial_complete(self, iteration: int, trials: list[Trial], trial: Trial, **info: Any) -> None:
        result = result_of(trial.last_result or {})
        what = "no result"
        if result is not None:
            what = (
                f"config {result.config_index}, seed {result.seed}: validation success "
                f"{result.validation_success:.3f}, margin {result.validation_margin:.3f} ({result.wall_time_s:.0f} s)"
            )
        print(f"[sweep] {self._done(trials)}/{self.total} trials done; {what}", flush=True)

    def on_trial_error(self, iteration: int, trials: list[Trial], trial: Trial, **info: Any) -> None:
        print(f"[sweep] trial {directory_name(trial)} failed: see its error above", flush=True)


def directory_name(trial: Trial) -> str:
    """Tune's folder of a trial: the name of its run folder."""
    spec = trial.config.get("trial", {})
    return trial_name(int(spec.get("config", -1)), int(spec.get("seed", -1)))
