"""A sweep trial's pieces: train.py's command line, the thread limits, the child process and its stop."""

import signal
import sys
import time
from pathlib import Path

from agents.sweep import trial as sweep_trial
from agents.sweep.trial import Child, result_of, thread_limits, train_argv

SETTINGS = {
    "timesteps": 256, "env": "bfr_gym/LineTracking-v2", "env_kwargs": {"free_axes": "ry"}, "n_envs": 2,
    "eval_every": 128, "eval_episodes": 2, "checkpoint_every": 0, "device": "cpu",
}  # fmt: skip


def test_train_argv_passes_the_trial_and_the_shared_settings():
    argv = train_argv(SETTINGS, {"config": 1, "seed": 10, "hyperparams": {"n_steps": 64}}, Path("/x/config1_seed10"))
    options = dict(zip(argv[::2], argv[1::2], strict=False))
    assert options["--out"] == "/x/config1_seed10" and options["--seed"] == "10"
    assert options["--hyperparams"] == '{"n_steps": 64}' and options["--env-kwargs"] == '{"free_axes": "ry"}'
    assert options["--n-envs"] == "2" and options["--eval-episodes"] == "2" and argv[-1] == "--no-progress-bar"


def test_thread_limits_hold_every_library_to_the_trial_cpus():
    assert set(thread_limits(3).values()) == {"3"} and "OMP_NUM_THREADS" in thread_limits(3)
    assert thread_limits(0)["OMP_NUM_THREADS"] == "1"


def test_child_output_is_printed_with_its_prefix_and_its_tail_kept(capfd):
    child = Child([sys.executable, "-c", "print('a'); print('b'); raise SystemExit(3)"], "t", {})
    status = None
    while status is None:
        status = child.wait(1.0)
    assert status == 3 and list(child.tail) == ["a", "b"]
    assert "[t] a\n[t] b\n" in capfd.readouterr().out


def test_stopping_a_child_sends_sigterm_first(tmp_path):
    marker = tmp_path / "saved"
    code = (
        "import signal, sys, time, pathlib\n"
        "def save(*_):\n"
        f"    pathlib.Path({str(marker)!r}).write_text('saved'); sys.exit(130)\n"
        "signal.signal(signal.SIGTERM, save)\nprint('ready', flush=True)\ntime.sleep(60)\n"
    )
    child = Child([sys.executable, "-c", code], "t", {})
    deadline = time.monotonic() + 30
    while "ready" not in child.tail and time.monotonic() < deadline:
        time.sleep(0.05)
    child.stop()
    assert child.process.returncode == 130 and marker.read_text() == "saved"


def test_a_child_that_ignores_sigterm_is_killed(monkeypatch):
    monkeypatch.setattr(sweep_trial, "SAVE_WAIT_S", 0.5)
    code = "import signal, time\nsignal.signal(signal.SIGTERM, signal.SIG_IGN)\nprint('ready', flush=True)\n"
    code += "time.sleep(60)"
    child = Child([sys.executable, "-c", code], "t", {})
    deadline = time.monotonic() + 30
    while "ready" not in child.tail and time.monotonic() < deadline:
        time.sleep(0.05)
    child.stop()
    assert child.process.returncode == -signal.SIGKILL


def test_result_of_ignores_tunes_own_keys_and_intermediate_results():
    metrics = {
        "config_index": 0, "seed": 0, "validation_success": 1.0, "validation_margin": 0.2, "final_success": None,
        "timesteps": 64, "wall_time_s": 3.0, "run": "r", "config": {"trial": {}}, "training_iteration": 4,
    }  # fmt: skip
    result = result_of(metrics)
    assert result is not None and result.validation_success == 1.0
    assert result_of({"running_s": 2.0, "config": {}}) is None
