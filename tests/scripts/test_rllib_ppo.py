"""scripts/rllib_ppo.py: RLlib's PPO (new API stack) trains an unmodified env id on local Ray."""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "scripts" / "rllib_ppo.py"


def load_module():
    spec = importlib.util.spec_from_file_location("rllib_ppo_script", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_two_iterations_sample_env_steps_in_a_remote_env_runner(tmp_path):
    """One remote env runner: the id is made in a Ray worker process, registered there by the setup hook."""
    out = tmp_path / "algo"
    command = [
        sys.executable, str(SCRIPT), "--iterations", "2", "--train-batch", "200", "--minibatch", "100", "--epochs", "1",
        "--num-env-runners", "1", "--num-cpus", "2", "--out", str(out),
    ]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    completed = subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True, timeout=400)
    output = completed.stdout + completed.stderr
    assert completed.returncode == 0, output
    assert "iteration 1/2: 200 env steps (200 in all)" in output
    assert "iteration 2/2: 200 env steps (400 in all)" in output
    assert out.is_dir() and any(out.iterdir())


def test_an_iteration_without_env_steps_fails_loudly():
    module = load_module()
    assert module.sampled_steps({"env_runners": {"num_env_steps_sampled": 200}}, 1) == (200, 200)
    with pytest.raises(module.NoStepsSampled, match="sampled no env step"):
        module.sampled_steps({"env_runners": {"num_env_steps_sampled": 0}}, 3)
    with pytest.raises(module.NoStepsSampled, match="iteration 1"):
        module.sampled_steps({}, 1)  # what train() returns when no env runner reported anything


def test_bad_arguments_are_refused(capsys):
    with pytest.raises(SystemExit) as exit_info:
        load_module().main(["--minibatch", "500", "--train-batch", "200"])
    assert exit_info.value.code == 2
    assert "--minibatch must not exceed --train-batch" in capsys.readouterr().err
