"""scripts/sweep.py on local Ray: a tiny sweep stopped by Ctrl-C after its first trial, then resumed; bad input."""

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "scripts" / "sweep.py"
#: Two configurations, one seed, trials of one 32-step rollout one after the other; 2 validation and held-out tasks.
TINY = [
    "--grid", '{"n_steps": [32], "batch_size": [32], "n_epochs": [1], "learning_rate": [0.0001, 0.0003]}',
    "--seeds", "0", "--timesteps", "32", "--eval-every", "0", "--eval-episodes", "2", "--checkpoint-every", "0",
    "--test-episodes", "2", "--max-concurrent", "1", "--num-cpus", "2",
]  # fmt: skip


def environment() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))


def load_module():
    spec = importlib.util.spec_from_file_location("sweep_script", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """The sweep stopped by SIGINT (to its process group, as Ctrl-C in a terminal) once its first trial finished,
    and its --resume: (output and status of each run, files as they were at the stop, out)."""
    out = tmp_path_factory.mktemp("sweep") / "sweep"
    command = [sys.executable, str(SCRIPT), "--out", str(out), *TINY]
    process = subprocess.Popen(
        command, cwd=REPO, env=environment(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True,
    )  # fmt: skip
    assert process.stdout is not None
    lines = []
    deadline = time.monotonic() + 400
    for line in process.stdout:
        lines.append(line)
        if line.startswith("[sweep] 1/2 trials done") or time.monotonic() > deadline:
            break
    os.killpg(process.pid, signal.SIGINT)
    rest, _ = process.communicate(timeout=120)
    first = "".join(lines) + rest, process.returncode
    at_stop = {
        name: path.read_bytes()
        for name, path in (
            ("trial", out / "runs" / "config0_seed0" / "summary.json"),
            ("sweep.md", out / "sweep.md"),
            ("summary.json", out / "summary.json"),
        )
    }
    resumed = subprocess.run(
        [*command, "--resume"], cwd=REPO, env=environment(), capture_output=True, text=True, timeout=400
    )
    return first, (resumed.stdout + resumed.stderr, resumed.returncode), at_stop, out


def test_ctrl_c_keeps_the_finished_trial_and_reports_what_finished(sweep):
    (output, status), _, at_stop, out = sweep
    assert status == 130, output
    assert "1 of 2 trials finished: no choice yet" in at_stop["sweep.md"].decode()
    summary = json.loads(at_stop["summary.json"])
    assert summary["best_config"] is None and summary["configurations"][0]["seeds_done"] == [0]
    assert summary["configurations"][1]["seeds_done"] == []
    assert {"model.zip", "best_model.zip", "train.rrd", "summary.json"} <= {
        p.name for p in (out / "runs" / "config0_seed0").iterdir()
    }


def test_resume_runs_only_what_had_not_finished(sweep):
    _, (output, status), at_stop, out = sweep
    assert status == 0, output
    assert "[config0_seed0] training PPO" not in output and "[config1_seed0] training PPO" in output
    assert (out / "runs" / "config0_seed0" / "summary.json").read_bytes() == at_stop["trial"]  # not run again
    assert "[sweep] 2/2 trials done" in output


def test_the_resumed_sweep_writes_the_table_the_choice_and_the_held_out_evaluation(sweep):
    _, _, _, out = sweep
    summary = json.loads((out / "summary.json").read_text())
    assert [c["complete"] for c in summary["configurations"]] == [True, True]
    best = summary["best_config"]
    means = [c["validation_success_mean"] for c in summary["configurations"]]
    assert best in (0, 1) and means[best] == max(means)
    assert summary["best_hyperparams"]["learning_rate"] == (0.0001, 0.0003)[best]
    (row,) = summary["held_out"]
    assert summary["held_out_over_seeds"] == {"success_mean": row["ppo"]["success_rate"], "success_ci95": None}
    assert row["seed"] == 0 and row["episodes"] == 2 and 0.0 <= row["ppo"]["success_rate"] <= 1.0
    assert row["model"].endswith(f"config{best}_seed0/best_model.zip") and "baseline" in row
    held_out = json.loads((out / "held_out" / "seed0" / "summary.json").read_text())
    assert held_out["seed"] == 10_000_000  # the held-out range, never seen by training or the choice
    text = (out / "sweep.md").read_text()
    assert f"**Best configuration: {best}**" in text and f"## Held-out evaluation of configuration {best}" in text
    for config in (0, 1):
        run = out / "runs" / f"config{config}_seed0"
        assert {"model.zip", "train.rrd", "summary.json"} <= {p.name for p in run.iterdir()}
        assert json.loads((run / "summary.json").read_text())["hyperparameters"]["n_steps"] == 32


def test_help_explains_every_option(capsys):
    with pytest.raises(SystemExit) as exit_info:
        load_module().main(["--help"])
    assert exit_info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    for option in (
        "--out", "--grid", "--seeds", "--space", "--timesteps", "--n-envs", "--eval-every", "--eval-episodes",
        "--test-episodes", "--cpus-per-trial", "--num-cpus", "--max-concurrent", "--address", "--resume",
        "learning_rate", "ray start --head", "held-out", "Exit status",
    ):  # fmt: skip
        assert option in text, option


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--grid", '{"learning_rat": [1]}'], "accepted are"),
        (["--grid", "[1]"], "maps PPOConfig fields"),
        (["--seeds", "0,x"], "--seeds integers"),
        (["--seeds", "0,1", "--n-envs", "2"], "would share training envs"),
        (["--resume"], "holds no sweep to continue"),
        (["--env-kwargs", '{"free_axes": "q"}', "--env", "bfr_gym/LineTracking-v2"], "unknown free axes"),
    ],
)
def test_bad_input_is_refused_before_ray_starts(tmp_path, capsys, args, message):
    out = tmp_path / "sweep"
    try:
        status = load_module().main(["--out", str(out), *args])
    except SystemExit as exc:  # argparse's own exit, for the env options (agents.common.cli)
        status = exc.code
    assert status == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_an_earlier_sweep_is_continued_only_with_its_own_settings(tmp_path):
    module = load_module()
    out = tmp_path / "sweep"
    out.mkdir()
    (out / "sweep.json").write_text("{}")  # a sweep stopped before Tune saved any state can start again
    assert module.check_out(module.parse_args(["--out", str(out)]), {}) is None
    (out / "tune").mkdir()
    (out / "tune" / "tuner.pkl").write_bytes(b"")
    fresh = module.parse_args(["--out", str(out)])
    assert "holds a sweep already: --resume continues it" in module.check_out(fresh, {})
    settings = {"space": {"grid": {}, "seeds": [0]}, "env": "e", "env_kwargs": {}, "timesteps": 1, "n_envs": 1}
    settings.update(eval_every=0, eval_episodes=1)
    (out / "sweep.json").write_text(json.dumps(settings))
    resume = module.parse_args(["--out", str(out), "--resume"])
    assert module.check_out(resume, settings) is None
    assert "changed: timesteps: 1 there, 2 here" in module.check_out(resume, settings | {"timesteps": 2})


def test_a_trial_reserves_one_cpu_for_native_envs_unless_told():
    """train.py steps the native vector env's envs in its own process (--vec auto), on either plant."""
    module = load_module()
    assert module.parse_args(["--n-envs", "16"]).cpus_per_trial == 1
    assert module.parse_args(["--n-envs", "4", "--env-kwargs", '{"plant": "dynamic"}']).cpus_per_trial == 1
    assert module.parse_args(["--n-envs", "16", "--cpus-per-trial", "3"]).cpus_per_trial == 3
