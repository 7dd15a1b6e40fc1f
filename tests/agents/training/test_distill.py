"""DAgger distillation of the witness: the labels rebuild the teacher, a fit learns them, the saved student loads and
acts as scripts/evaluate.py plays it, and the CLI runs end to end on validation seeds only."""

import dataclasses
import importlib.util
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import bfr_gym  # noqa: F401 (registers the ids)
from agents.common import seeds
from agents.evaluation.rollouts import run_episode
from agents.policies.obstacle_avoidance import ObstacleRepulsionPolicy
from agents.policies.obstacle_residual import RepulsionResidualPolicy, augmented
from agents.policies.residual import combine
from agents.policies.witness import WitnessPolicy
from agents.training.distill import (
    OBSTACLE_ID,
    Dataset,
    DistillConfig,
    Teacher,
    actor_mean,
    collect,
    compare,
    fit,
    make_student,
    validate,
)
from agents.training.ppo import load_policy
from bfr_gym.errors import ConfigurationError

ID = OBSTACLE_ID
SCRIPT = Path(__file__).resolve().parents[3] / "scripts" / "distill.py"


@pytest.fixture(scope="module")
def env():
    made = gym.make(ID)
    yield made
    made.close()


def test_labels_rebuild_the_teacher_and_a_fit_learns_them(env, tmp_path):
    config = DistillConfig(residual_scale=2.0, epochs=1, hard_only=False)
    student, data = make_student(config), Dataset()
    played = collect(env, student, [3], 1.0, config, data)
    inputs, targets = data.arrays()
    assert played["steps"] == played["teacher_steps"] == len(inputs) > 20
    assert inputs.shape == (len(inputs), 94 + 7) and targets.shape == (len(inputs), 7)
    # beta 1 played the teacher: replaying its actions (prior + scale * target, scale 2 reaches any) gives the labels
    env.reset(seed=3)
    prior_policy, teacher = ObstacleRepulsionPolicy(env), Teacher(env, config.teacher_repulsion)
    obs, _ = env.reset(seed=3)
    for x, y in zip(inputs[:20], targets[:20], strict=True):
        prior = prior_policy.predict(obs)[0]
        np.testing.assert_allclose(x, augmented(obs, prior), atol=1e-6)
        np.testing.assert_allclose(combine(prior, y, 2.0), teacher.predict(obs)[0], atol=1e-5)
        obs = env.step(teacher.predict(obs)[0])[0]
    with torch.no_grad():
        before = float(
            torch.mean((actor_mean(student.policy, torch.as_tensor(inputs)) - torch.as_tensor(targets)) ** 2)
        )
    after = fit(student.policy, inputs, targets, dataclasses.replace(config, epochs=30, batch_size=64))
    assert after < 0.5 * before

    student.save(tmp_path / "student.zip")
    loaded = load_policy(tmp_path / "student.zip", env, ID)  # the checks scripts/evaluate.py makes
    assert loaded.__dict__["bfr_config"]["residual_scale"] == 2.0
    [episode] = validate(env, loaded, [seeds.VALIDATION_SEED_START])
    assert episode.seed == seeds.VALIDATION_SEED_START and episode.steps > 0
    policy = RepulsionResidualPolicy(env, loaded, 2.0)
    obs, _ = env.reset(seed=5)
    x = augmented(obs, prior_policy.predict(obs)[0])
    with torch.no_grad():
        mean = actor_mean(loaded.policy, torch.as_tensor(x[None])).numpy()[0]
    np.testing.assert_allclose(policy.predict(obs)[0], combine(x[-7:], mean, 2.0), atol=1e-6)


def test_the_teacher_without_repulsion_is_the_witness_and_with_it_differs_near_obstacles(env):
    witness, plain, pushed = WitnessPolicy(env), Teacher(env, 0.0), Teacher(env, 1.0)
    obs, _ = env.reset(seed=3)
    differ, terminated, truncated = 0, False, False
    while not (terminated or truncated):  # the zero policy: it runs into an obstacle, the repulsion pushes first
        np.testing.assert_array_equal(plain.predict(obs)[0], witness.predict(obs)[0])
        differ += not np.allclose(pushed.predict(obs)[0], witness.predict(obs)[0])
        obs, _, terminated, truncated, _ = env.step(np.zeros(7, np.float32))
    assert differ > 0


def test_hard_only_labels_zero_residuals_where_the_repulsion_succeeds(env):
    repulsion = ObstacleRepulsionPolicy(env)
    solved = next(seed for seed in range(20) if run_episode(env, repulsion, seed).success)
    data = Dataset()
    collect(env, make_student(DistillConfig()), [solved], 0.0, DistillConfig(hard_only=True), data)
    targets = data.arrays()[1]
    assert len(targets) > 20 and not targets.any()  # the student acted (beta 0) and every label is "no change"


def test_a_fresh_student_is_the_repulsion(env):
    student = make_student(DistillConfig())
    prior_policy = ObstacleRepulsionPolicy(env)
    obs, _ = env.reset(seed=11)
    x = augmented(obs, prior_policy.predict(obs)[0])
    with torch.no_grad():
        mean = actor_mean(student.policy, torch.as_tensor(x[None])).numpy()[0]
    assert np.abs(mean).max() < 0.05  # SB3's output layer starts near 0


def test_compare_pairs_by_seed_and_counts_failures():
    mine = [
        {"seed": 1, "success": True, "end_reason": "success"},
        {"seed": 2, "success": False, "end_reason": "collision"},
        {"seed": 3, "success": True, "end_reason": "success"},
    ]
    theirs = [{**mine[0], "success": False}, {**mine[1], "success": True}, {**mine[2], "success": False}]
    got = compare(mine, theirs)
    assert (got["successes"], got["wins"], got["losses"], got["ties"]) == (2, 2, 1, 0)
    assert got["failures"] == {"collision": 1}
    with pytest.raises(ConfigurationError):
        compare(mine, theirs[::-1])


def test_config_keeps_training_tasks_below_the_validation_seeds():
    with pytest.raises(ConfigurationError):
        DistillConfig(seed=10)  # 1,000,000 onwards is not training
    with pytest.raises(ConfigurationError):
        DistillConfig(beta=1.5)
    assert DistillConfig().ppo_config().policy == "repulsion"


def test_cli_runs_and_writes_the_best_model(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("distill_script", SCRIPT)
    assert spec is not None and spec.loader is not None
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    tasks = [{"seed": seed, "success": True, "end_reason": "success"} for seed in seeds.validation_seeds(2)]
    (tmp_path / "given.json").write_text(json.dumps({"repulsion": tasks}))
    args = ["--out", str(tmp_path), "--iterations", "1", "--episodes", "1", "--validation-episodes", "2"]
    assert script.main([*args, "--epochs", "1", "--reference", str(tmp_path / "given.json")]) == 0
    progress = json.loads((tmp_path / "progress.json").read_text())
    [row] = progress["iterations"]
    assert [t["seed"] for t in row["validation_tasks"]] == seeds.validation_seeds(2)
    assert row["validation"]["repulsion"]["losses"] == 2 - row["validation_successes"]  # paired with the reference
    assert (tmp_path / "best_model.zip").is_file() and (tmp_path / "reference.json").is_file()
    assert script.main([*args, "--validation-episodes", "3", "--reference", str(tmp_path / "given.json")]) == 2
    with pytest.raises(SystemExit) as bad:
        script.main([*args, "--beta", "2"])
    assert bad.value.code == 2 and "beta" in capsys.readouterr().err
