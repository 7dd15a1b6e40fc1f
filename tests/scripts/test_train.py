"""scripts/train.py end to end: outputs, summary schema, the rerun recording, resuming, Ctrl-C."""

import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from tests.scripts.support import ended_pid, leave_temporary

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "scripts" / "train.py"
#: Tiny PPO settings so that a run takes seconds: rollouts of 32 steps per env.
TINY = ["--hyperparams", '{"n_steps": 32, "batch_size": 32, "n_epochs": 1}']
SUMMARY_KEYS = {"env_id", "timesteps", "wall_time_s", "final_eval_success_rate", "seed"}
CURVES = {
    "/training/episode/return",
    "/training/episode/success_rate",
    "/training/episode/joint_margin",
    "/training/episode/max_bound_usage",
    "/training/eval/success_rate",
    "/training/ppo/value_loss",
    "/training/ppo/policy_gradient_loss",
    "/training/ppo/entropy_loss",
    "/about",
}
ROLLOUT = {"world/path", "world/robot/links", "world/tcp", "world/tcp_trace", "joints/q_normalised"}


def environment() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))


def run_script(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], cwd=REPO, env=environment(), capture_output=True, text=True, timeout=300
    )


def load_module():
    spec = importlib.util.spec_from_file_location("train_script", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def entity_paths(path: Path) -> set[str]:
    return {chunk.entity_path for chunk in RrdReader(path).stream()}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """Two envs in subprocesses, 128 steps, an evaluation and a checkpoint every 64; in a folder where a killed
    run left temporary files."""
    out = tmp_path_factory.mktemp("train")
    (out / "checkpoints").mkdir()
    dead = ended_pid()
    leave_temporary(out, "summary.json", dead, b'{"half')
    leave_temporary(out / "checkpoints", "ppo_000000064.zip", dead)
    completed = run_script(
        "--out", str(out), "--timesteps", "128", "--n-envs", "2", "--seed", "3", "--eval-every", "64",
        "--eval-episodes", "1", "--checkpoint-every", "64", *TINY,
    )  # fmt: skip
    return completed, out


def test_outputs_and_summary(run):
    completed, out = run
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert {p.name for p in out.iterdir()} == {  # the killed run's temporary files are gone
        "model.zip",
        "best_model.zip",
        "best_model.json",
        "summary.json",
        "train.rrd",
        "checkpoints",
    }
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["ppo_000000064.zip", "ppo_000000128.zip"]
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= SUMMARY_KEYS
    assert summary["env_id"] == "bfr_gym/RandomLine-v3"
    assert summary["timesteps"] == 128 and summary["seed"] == 3 and summary["interrupted"] is False
    assert isinstance(summary["wall_time_s"], float) and summary["wall_time_s"] > 0
    assert 0.0 <= summary["final_eval_success_rate"] <= 1.0
    assert summary["hyperparameters"]["n_steps"] == 32
    assert "[eval @ 64 steps] success rate" in completed.stdout
    assert completed.stdout.count("a temporary file left by an ended run") == 2
    best = summary["best_eval"]
    assert best["timesteps"] in (64, 128) and 0.0 <= best["success_rate"] <= 1.0
    assert summary["validation"] == {
        "env_id": summary["env_id"], "env_kwargs": {}, "first_seed": 5_000_000, "episodes": 1,
    }  # fmt: skip
    record = json.loads((out / "best_model.json").read_text())
    assert {k: record[k] for k in best} == best and record["validation"] == summary["validation"]


def test_best_model_is_the_best_validation_evaluation():
    """Higher success wins; at equal success the higher margin; a worse later evaluation keeps the earlier."""
    from agents.training.callback import TrainingCallback

    saved = []
    callback = TrainingCallback.__new__(TrainingCallback)
    callback.best, callback.save_best = None, saved.append
    for step, (rate, margin) in enumerate([(0.8, 0.2), (0.9, 0.1), (0.9, 0.15), (0.9, 0.12), (0.85, 0.3)]):
        callback.consider_best(step, rate, margin)
    assert saved == [0, 1, 2] and callback.best == (0.9, 0.15, 2)


def test_recording_has_curves_and_evaluation_rollouts(run):
    _, out = run
    paths = entity_paths(out / "train.rrd")
    assert paths >= CURVES
    for step in (64, 128):
        prefix = f"/eval/step_{step:09d}/"
        assert {p.removeprefix(prefix) for p in paths if p.startswith(prefix)} >= ROLLOUT
    reader = RrdReader(out / "train.rrd")
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) >= 1


def test_model_loads_and_predicts(run):
    from stable_baselines3 import PPO

    _, out = run
    model = PPO.load(out / "model.zip", device="cpu")
    assert model.num_timesteps == 128
    action, _ = model.predict(model.observation_space.sample(), deterministic=True)
    assert action.shape == (7,)


def test_resume_continues_the_step_count(run, tmp_path):
    _, out = run
    completed = run_script(
        "--out", str(tmp_path), "--resume", str(out / "model.zip"), "--timesteps", "192", "--n-envs", "1",
        "--eval-episodes", "0", "--checkpoint-every", "0", "--no-progress-bar",
    )  # fmt: skip
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert "resumed" in completed.stdout and "from 128 to 192 steps" in completed.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["timesteps"] == 192
    assert summary["resumed_from"] == str(out / "model.zip")
    assert summary["final_eval_success_rate"] is None
    assert "/training/ppo/value_loss" in entity_paths(tmp_path / "train.rrd")


def resume_into(out, *args: str) -> subprocess.CompletedProcess[str]:
    """Resume ``out/model.zip`` (128 steps) into ``out`` to 192 steps, evaluating every rollout of 32 steps."""
    return run_script(
        "--out", str(out), "--resume", str(out / "model.zip"), "--timesteps", "192", "--n-envs", "1",
        "--eval-every", "32", "--checkpoint-every", "0", "--no-progress-bar", *args,
    )  # fmt: skip


def test_resume_keeps_an_earlier_better_best_model(run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(run[1], out)
    old = (out / "best_model.zip").read_bytes()
    record = json.loads((out / "best_model.json").read_text())
    record["success_rate"] = 2.0  # better than any evaluation can be
    (out / "best_model.json").write_text(json.dumps(record))

    completed = resume_into(out, "--eval-episodes", "1")

    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert "on the same validation tasks; this run replaces it only with a better evaluation" in completed.stdout
    assert completed.stdout.count("[eval @") == 2  # at 160 and 192 steps
    assert (out / "best_model.zip").read_bytes() == old
    assert json.loads((out / "best_model.json").read_text()) == record
    summary = json.loads((out / "summary.json").read_text())
    assert summary["best_eval"] == {k: record[k] for k in ("success_rate", "mean_joint_margin", "timesteps")}
    assert not list(out.glob("best_model_until_*"))


def test_resume_on_other_validation_tasks_keeps_the_old_best_model_aside(run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(run[1], out)
    old = (out / "best_model.zip").read_bytes()
    old_record = json.loads((out / "best_model.json").read_text())

    completed = resume_into(out, "--eval-episodes", "2")

    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert "was scored on other validation tasks: episodes 2 here, 1 there" in completed.stdout
    assert "first moves that file to best_model_until_000000128.zip" in completed.stdout
    assert (out / "best_model_until_000000128.zip").read_bytes() == old
    assert json.loads((out / "best_model_until_000000128.json").read_text()) == old_record
    record = json.loads((out / "best_model.json").read_text())
    assert record["validation"]["episodes"] == 2 and record["timesteps"] in (160, 192)
    assert (out / "train_until_000000128.rrd").is_file()  # the first run's recording, kept likewise


def test_a_fresh_run_into_the_same_folder_keeps_the_earlier_best_model_aside(run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(run[1], out)
    old = (out / "best_model.zip").read_bytes()
    completed = run_script(
        "--out", str(out), "--timesteps", "64", "--n-envs", "1", "--eval-every", "64", "--eval-episodes", "1",
        "--checkpoint-every", "0", "--no-progress-bar", *TINY,
    )  # fmt: skip
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert "is from an earlier run; this run first moves it to best_model_of_an_earlier_run.zip" in completed.stdout
    assert (out / "best_model_of_an_earlier_run.zip").read_bytes() == old
    assert (out / "best_model.zip").read_bytes() != old


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # a killed recorder never wrote its footer
def test_a_run_killed_outright_leaves_nothing_the_next_run_does_not_clear(tmp_path):
    """SIGKILL cannot be caught: the next run removes the temporary files and keeps the recording."""
    args = [
        "--out", str(tmp_path), "--timesteps", "1000000", "--n-envs", "1", "--eval-every", "32",
        "--eval-episodes", "1", "--checkpoint-every", "0", "--no-progress-bar", *TINY,
    ]  # fmt: skip
    process = subprocess.Popen(
        [sys.executable, str(SCRIPT), *args], cwd=REPO, env=environment(), stdout=subprocess.PIPE, text=True
    )
    assert process.stdout is not None
    deadline = time.monotonic() + 240
    for line in process.stdout:
        if line.startswith("[eval @") or time.monotonic() > deadline:
            break
    process.kill()
    process.communicate(timeout=60)
    left = tmp_path / f".train.{process.pid}.tmp.rrd"
    assert left.is_file()

    completed = run_script(
        "--out", str(tmp_path), "--timesteps", "32", "--n-envs", "1", "--eval-episodes", "0", "--no-progress-bar",
        *TINY,
    )  # fmt: skip

    assert completed.returncode == 0, completed.stdout + completed.stderr
    kept = tmp_path / f"train_unfinished_{process.pid}.rrd"
    assert f"as {kept}" in completed.stdout
    assert not list(tmp_path.rglob(".*tmp*"))
    assert "/training/eval/success_rate" in entity_paths(kept)  # what the killed run recorded


def test_ctrl_c_leaves_a_checkpoint_and_a_readable_recording(tmp_path):
    args = [
        "--out", str(tmp_path), "--timesteps", "1000000", "--n-envs", "2", "--eval-every", "64",
        "--eval-episodes", "1", "--checkpoint-every", "0", "--no-progress-bar", *TINY,
    ]  # fmt: skip
    process = subprocess.Popen(
        [sys.executable, str(SCRIPT), *args],
        cwd=REPO,
        env=environment(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        # As a background job of a script starts: SIGINT ignored, which train.py must override to save on Ctrl-C.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    assert process.stdout is not None
    lines = []
    deadline = time.monotonic() + 240
    for line in process.stdout:  # wait until training is under way
        lines.append(line)
        if line.startswith("[eval @") or time.monotonic() > deadline:
            break
    process.send_signal(signal.SIGINT)
    rest, _ = process.communicate(timeout=300)  # a cold numba cache in a fresh clone makes the save slow
    output = "".join(lines) + rest
    assert process.returncode == 130, output
    assert "interrupted at" in output
    checkpoints = list((tmp_path / "checkpoints").glob("ppo_*_interrupted.zip"))
    assert len(checkpoints) == 1, output
    assert {"model.zip", "summary.json", "train.rrd"} <= {p.name for p in tmp_path.iterdir()}
    assert not list(tmp_path.glob(".*tmp*")), "temporary files left behind"
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["final_eval_success_rate"] is None
    assert summary["timesteps"] >= 64
    paths = entity_paths(tmp_path / "train.rrd")
    assert {"/training/eval/success_rate", "/eval/step_000000064/world/robot/links"} <= paths


def test_help_explains_every_option(capsys):
    module = load_module()
    with pytest.raises(SystemExit) as exit_info:
        module.main(["--help"])
    assert exit_info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())  # argparse re-wraps lines
    for option in (
        "--env", "--env-kwargs", "--robot", "--n-envs", "--seed", "--timesteps", "--out", "--resume", "--hyperparams",
        "--eval-every", "--eval-episodes", "--checkpoint-every", "--hard-seeds", "--device", "--spawn", "SubprocVecEnv",
        "--vec", "native",
        "learning_rate", "log_std_init", "model.zip", "summary.json", "train.rrd", "joint margin",
    ):  # fmt: skip
        assert option in text, option


def test_bad_hyperparameter_is_refused(tmp_path, capsys):
    module = load_module()
    assert module.main(["--out", str(tmp_path), "--hyperparams", '{"learning_rat": 1}']) == 2
    assert "accepted are" in capsys.readouterr().err
    assert not (tmp_path / "model.zip").exists()


def test_resume_may_change_only_the_training_reward(tmp_path, capsys):
    module = load_module()
    with pytest.raises(SystemExit) as exit_info:
        module.main(["--resume", str(tmp_path / "x.zip"), "--hyperparams", '{"n_steps": 64}'])
    assert exit_info.value.code == 2
    expected = "may only change margin_reward, failure_reward, cost_penalty, residual_cost, hard_fraction"
    assert expected in capsys.readouterr().err


LOOKAHEAD = '{"policy": "lookahead", "hard_fraction": 1.0, "n_steps": 32, "batch_size": 32, "n_epochs": 1}'


def test_the_lookahead_residual_trains_on_replayed_tasks_and_acts_on_the_plain_env(tmp_path):
    """policy 'lookahead' with --hard-seeds: a run that records its evaluations, whose model starts near the
    lookahead policy and acts on the env's own observations through agents.policies.learned.learned_policy."""
    import gymnasium as gym
    import numpy as np
    from stable_baselines3 import PPO

    import bfr_gym  # noqa: F401
    from agents.policies.learned import learned_policy
    from agents.policies.lookahead import LookaheadPolicy
    from agents.policies.residual import LookaheadResidualPolicy

    pool = tmp_path / "pool.json"
    pool.write_text(json.dumps({"env_id": "bfr_gym/RandomLine-v3", "failures": [244]}))
    out = tmp_path / "run"
    completed = run_script(
        "--out", str(out), "--timesteps", "64", "--n-envs", "1", "--eval-every", "32", "--eval-episodes", "1",
        "--checkpoint-every", "0", "--hard-seeds", str(pool), "--hyperparams", LOOKAHEAD,
    )  # fmt: skip
    assert completed.returncode == 0, completed.stdout + completed.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert [e["timesteps"] for e in summary["evaluations"]] == [32, 64]
    assert summary["hyperparameters"]["policy"] == "lookahead"
    env = gym.make("bfr_gym/RandomLine-v3")
    policy = learned_policy(env, PPO.load(out / "model.zip", device="cpu"))
    assert isinstance(policy, LookaheadResidualPolicy)
    obs, _ = env.reset(seed=5)
    action = policy.predict(obs)[0]
    assert action.shape == (7,) and np.abs(action - LookaheadPolicy(env).predict(obs)[0]).max() < 0.05


def test_the_lookahead_residual_trains_on_the_native_envs(tmp_path):
    """policy 'lookahead' without replay on --vec native: its lookahead for both envs in one compiled call."""
    out = tmp_path / "run"
    settings = LOOKAHEAD.replace('"hard_fraction": 1.0', '"hard_fraction": 0.0')
    completed = run_script(
        "--out", str(out), "--timesteps", "64", "--n-envs", "2", "--vec", "native", "--eval-every", "0",
        "--eval-episodes", "0", "--checkpoint-every", "0", "--hyperparams", settings,
    )  # fmt: skip
    assert completed.returncode == 0, completed.stdout + completed.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["timesteps"] >= 64 and summary["hyperparameters"]["policy"] == "lookahead"


def test_the_swivel_trains_on_the_native_obstacle_envs_and_evaluate_py_plays_it(tmp_path):
    """policy 'swivel' on ObstacleLine: one action per env on the native envs, validated as it trains, and the
    saved model plays through scripts/evaluate.py (whose space check knows its one action)."""
    out = tmp_path / "run"
    completed = run_script(
        "--env", "bfr_gym/ObstacleLine-v3", "--out", str(out), "--timesteps", "64", "--n-envs", "2",
        "--eval-every", "64", "--eval-episodes", "1", "--checkpoint-every", "0",
        "--hyperparams", '{"policy": "swivel", "residual_scale": 0.3, "n_steps": 32, "batch_size": 32, "n_epochs": 1}',
    )  # fmt: skip
    assert completed.returncode == 0, completed.stdout + completed.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["hyperparameters"]["policy"] == "swivel" and summary["evaluations"][0]["timesteps"] == 64
    spec = importlib.util.spec_from_file_location("evaluate_script", REPO / "scripts" / "evaluate.py")
    assert spec is not None and spec.loader is not None
    evaluate = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(evaluate)
    assert evaluate.main(["--env", "bfr_gym/ObstacleLine-v3", "--policies", "repulsion,ppo", "--model",
                          str(out / "model.zip"), "--episodes", "1", "--record", "0", "--workers", "1",
                          "--out", str(tmp_path / "eval")]) == 0  # fmt: skip
    paired = json.loads((tmp_path / "eval" / "summary.json").read_text())["learned_vs_hand_coded"]
    assert list(paired) == ["repulsion"]


def test_an_obstacle_residual_on_an_id_without_obstacles_is_refused(tmp_path, capsys):
    for policy in ("repulsion", "swivel"):
        hyperparams = json.dumps({"policy": policy})
        assert load_module().main(["--out", str(tmp_path / policy), "--hyperparams", hyperparams]) == 2
        assert "needs an obstacle env, got RandomLineEnv" in capsys.readouterr().err


def test_a_bad_hard_seed_file_is_refused(tmp_path, capsys):
    module = load_module()
    pool = tmp_path / "pool.json"
    pool.write_text(json.dumps({"failures": [10_000_000]}))  # a held-out seed
    argv = ["--out", str(tmp_path / "run"), "--hard-seeds", str(pool), "--hyperparams", LOOKAHEAD]
    assert module.main(argv) == 2
    assert "training seeds" in capsys.readouterr().err


def test_the_default_pool_is_refused_for_another_env(tmp_path, capsys):
    """The default run replays RandomLine-v3's screened tasks: on another env it stops before training, saying how
    to screen that env or train without replay."""
    module = load_module()
    argv = ["--out", str(tmp_path / "run"), "--env", "bfr_gym/LineTracking-v2", "--hyperparams", '{"n_steps": 32}']
    assert module.main(argv) == 2
    err = capsys.readouterr().err
    assert "holds tasks of bfr_gym/RandomLine-v3" in err and "hard_fraction 0" in err
    assert not (tmp_path / "run" / "model.zip").exists()


def test_a_crash_leaves_a_checkpoint_and_a_readable_recording(tmp_path, monkeypatch):
    """An error during training (here raised by the callback at step 40) saves the model before it propagates."""
    module = load_module()
    original = module.TrainingCallback._on_step

    def crash_at_40(self):
        if self.num_timesteps >= 40:
            raise RuntimeError("a crash")
        return original(self)

    monkeypatch.setattr(module.TrainingCallback, "_on_step", crash_at_40)
    handlers = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    argv = ["--out", str(tmp_path), "--timesteps", "1000", "--n-envs", "1", "--eval-episodes", "0", "--no-progress-bar"]
    try:
        with pytest.raises(RuntimeError, match="a crash"):
            module.main([*argv, *TINY])
    finally:  # main() installed its own in this process
        for signum, handler in handlers.items():
            signal.signal(signum, handler)
    assert [p.name for p in (tmp_path / "checkpoints").iterdir()] == ["ppo_000000040_crashed.zip"]
    assert "/training/episode/return" in entity_paths(tmp_path / "train.rrd")


def test_the_defaults_are_the_shipped_policys_run():
    """agents/policies/random_line_ppo.json records the run that made the shipped policy: its command with
    today's defaults gives every setting of that run, so the command reproduces it."""
    from agents.training.ppo_config import PPOConfig

    note = json.loads((REPO / "agents" / "policies" / "random_line_ppo.json").read_text())
    script, *argv = note["command"].split()
    assert script == "scripts/train.py"
    args = load_module().parse_args(argv)
    assert {name: getattr(args, name) for name in note["settings"]} == note["settings"]
    assert PPOConfig().as_dict() == note["hyperparameters"]
