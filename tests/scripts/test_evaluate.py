"""scripts/evaluate.py end to end: the default policies on held-out tasks, the reports, refusing a misfit policy."""

import importlib.util
import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from agents.common import seeds
from agents.training.ppo import SHIPPED_POLICIES
from tests.scripts.support import ended_pid, leave_temporary

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "scripts" / "evaluate.py"
POLICIES = ("zero", "baseline", "lookahead", "ppo")
METRICS = {
    "success_rate",
    "success_ci_low",
    "success_ci_high",
    "mean_joint_margin",
    "min_joint_margin",
    "max_bound_usage",
    "violations",
    "mean_final_position_error",
    "mean_final_orientation_error",
    "mean_return",
}


def load_module():
    spec = importlib.util.spec_from_file_location("evaluate_script", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("evaluate")
    leave_temporary(out, "eval.rrd", ended_pid())  # a killed run's, empty
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    completed = subprocess.run(
        [sys.executable, str(SCRIPT), "--episodes", "3", "--record", "1", "--workers", "2", "--out", str(out)],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    return completed, out


def test_the_shipped_policy_exists_and_is_small():
    path = SHIPPED_POLICIES["bfr_gym/RandomLine-v3"]
    assert path.is_file()
    assert path.stat().st_size < 1_000_000
    note = path.with_suffix(".json")
    assert note.is_file()
    assert {"command", "seed", "timesteps"} <= set(json.loads(note.read_text()))


def test_summary_schema(run):
    completed, out = run
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert {p.name for p in out.iterdir()} == {"summary.json", "comparison.md", "evaluation.png", "eval.rrd"}
    assert "a temporary file left by an ended run" in completed.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert {"env_id", "episodes", "seed", "policies"} <= set(summary)
    assert summary["env_id"] == "bfr_gym/RandomLine-v3"
    assert summary["episodes"] == 3 and summary["seed"] == seeds.TEST_SEED_START
    assert set(summary["policies"]) == set(POLICIES)
    for metrics in summary["policies"].values():
        assert set(metrics) == METRICS
        assert isinstance(metrics["violations"], int) and metrics["violations"] == 0  # the controller's guarantee
        assert 0.0 <= metrics["success_ci_low"] <= metrics["success_rate"] <= metrics["success_ci_high"] <= 1.0
        assert 0.0 <= metrics["min_joint_margin"] <= metrics["mean_joint_margin"] <= 1.0
        assert metrics["mean_final_position_error"] >= 0.0 and metrics["mean_final_orientation_error"] >= 0.0
    assert "[  12/12]" in completed.stdout  # progress lines
    assert set(summary["paired_vs_baseline"]) == {"zero", "lookahead", "ppo"}
    for paired in summary["paired_vs_baseline"].values():
        assert paired["wins"] + paired["losses"] + paired["ties"] == 3 and 0.0 <= paired["p_value"] <= 1.0
    assert list(summary["learned_vs_hand_coded"]) == ["lookahead", "baseline", "zero"]  # the strongest first
    tasks = summary["tasks"]
    for name, paired in summary["learned_vs_hand_coded"].items():
        won = sum(p["success"] and not o["success"] for p, o in zip(tasks["ppo"], tasks[name], strict=True))
        assert paired["wins"] == won and paired["wins"] + paired["losses"] + paired["ties"] == 3


def test_comparison_table(run):
    _, out = run
    text = (out / "comparison.md").read_text()
    assert "| policy | success rate | mean joint margin |" in text
    for label in ("zero", "eq. 13 baseline", "learned (PPO)"):
        assert f"| {label}" in text


def test_plot_is_a_png(run):
    data = (run[1] / "evaluation.png").read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", data[16:24])
    assert width >= 800 and height >= 500


def test_recording(run):
    _, out = run
    reader = RrdReader(out / "eval.rrd")
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    paths = {chunk.entity_path for chunk in reader.stream()}
    assert "/comparison" in paths
    first = seeds.TEST_SEED_START
    for name in POLICIES:
        assert f"/episodes/joint_margin/{name}" in paths
        for entity in ("world/robot/links", "world/tcp_trace", "world/path", "joints/q_normalised"):
            assert f"/rollouts/task_{first}/{name}/{entity}" in paths
    assert not any(p.startswith(f"/rollouts/task_{first + 1}") for p in paths)  # --record 1


def test_a_policy_for_other_spaces_is_refused(tmp_path, capsys):
    import gymnasium as gym
    from stable_baselines3 import PPO

    foreign = tmp_path / "pendulum.zip"
    PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=16, batch_size=16, device="cpu").save(foreign)
    module = load_module()
    assert module.main(["--model", str(foreign), "--episodes", "1", "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert "does not fit bfr_gym/RandomLine-v3" in error
    assert "(3,)" in error and "(62,)" in error  # both observation sizes named
    assert not (tmp_path / "out").exists()


def test_a_training_seed_is_refused(capsys):
    module = load_module()
    with pytest.raises(SystemExit) as exit_info:
        module.main(["--seed", "5"])
    assert exit_info.value.code == 2
    assert "lower seeds are used for training" in capsys.readouterr().err


def help_text(module, capsys) -> str:
    with pytest.raises(SystemExit) as exit_info:
        module.main(["--help"])
    assert exit_info.value.code == 0
    return " ".join(capsys.readouterr().out.split())  # argparse re-wraps lines


def test_help_names_the_shipped_policy_inside_and_outside_the_checkout(monkeypatch, capsys):
    module = load_module()
    assert "policy agents/policies/random_line_ppo.zip." in help_text(module, capsys)  # a checkout
    installed = Path("/usr/lib/python3/site-packages/agents/policies/random_line_ppo.zip")  # pip install .
    monkeypatch.setitem(module.SHIPPED_POLICIES, module.DEFAULT_ENV, installed)
    text = help_text(module, capsys).replace(" ", "")  # argparse breaks a long path anywhere
    assert f"policy{installed}." in text


def test_help_explains_every_option(capsys):
    module = load_module()
    text = help_text(module, capsys)
    for option in (
        "--env", "--env-kwargs", "--robot", "--model", "--episodes", "--policies", "--seed", "--workers", "--record",
        "--out",
        "--spawn",
        "random_line_ppo.zip", "mean_joint_margin", "MEAN over its steps", "violations", "10,000,000",
    ):  # fmt: skip
        assert option in text, option


def test_policies_choose_the_rows_and_the_learned_policy_is_only_loaded_when_chosen(tmp_path, capsys):
    module = load_module()
    out = tmp_path / "out"
    assert module.main(["--policies", "baseline", "--model", str(tmp_path / "missing.zip"), "--episodes", "2",
                        "--workers", "1", "--record", "0", "--out", str(out)]) == 0  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["policies"]) == {"baseline"} and summary["model"] is None
    assert summary["paired_vs_baseline"] == {}


def test_unknown_policies_are_refused(capsys):
    with pytest.raises(SystemExit):
        load_module().parse_args(["--policies", "baseline,magic"])
    names = "zero, baseline, lookahead, repulsion, ppo, witness, search"
    assert f"--policies takes distinct names from {names}" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("env_args", "seed", "infeasible"),
    [
        ([], 10_000_003, []),  # eq. 13 fails it, the planner solves it
        (["--env", "bfr_gym/LineTracking-v2", "--env-kwargs", '{"free_axes": "none"}'], 10_000_000, [10_000_000]),
    ],  # the paper's line without free axes is proven infeasible (RandomLine-v3 draws no such task)
)
def test_the_search_planner_row_and_infeasible_tasks(tmp_path, env_args, seed, infeasible):
    module = load_module()
    out = tmp_path / "out"
    argv = ["--policies", "baseline,search", "--seed", str(seed), "--episodes", "1", "--workers", "1", "--record", "0"]
    assert module.main([*env_args, *argv, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["policies"]["baseline"]["success_rate"] == 0.0
    assert summary["policies"]["search"]["success_rate"] == (0.0 if infeasible else 1.0)
    assert summary["infeasible_tasks"] == infeasible
    assert "proven infeasible for any policy" in (out / "comparison.md").read_text()


def test_obstacle_policies_and_the_obstacles_in_the_recording(tmp_path, capsys):
    """On ObstacleLine: the repulsion and witness rows, every task's outcome, the obstacles and the clearance in 3-D."""
    module = load_module()
    out = tmp_path / "out"
    assert module.main(["--env", "bfr_gym/ObstacleLine-v3", "--policies", "baseline,repulsion,witness", "--episodes",
                        "2", "--workers", "1", "--record", "1", "--out", str(out)]) == 0  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["tasks"]) == {"baseline", "repulsion", "witness"}
    assert [t["seed"] for t in summary["tasks"]["witness"]] == [seeds.TEST_SEED_START, seeds.TEST_SEED_START + 1]
    paths = {chunk.entity_path for chunk in RrdReader(out / "eval.rrd").stream()}
    first = f"/rollouts/task_{seeds.TEST_SEED_START}"
    for name in ("baseline", "repulsion", "witness"):
        assert any(p.startswith(f"{first}/{name}/world/obstacles/") for p in paths), name
        assert f"{first}/{name}/world/clearance" in paths
    with pytest.raises(SystemExit):
        module.parse_args(["--policies", "baseline,witness"])
    assert "needs an obstacle id" in capsys.readouterr().err
