"""The independent judge and the attackers of agents/evaluation/attacks.py, and scripts/attack.py end to end (small)."""

import importlib.util
import json
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import bfr_gym
from agents.evaluation.attacks import ATTACKER_NAMES, Greedy, make_attacker, run_attack
from agents.evaluation.judge import Judge, rotation_vector

SCRIPT = Path(__file__).resolve().parents[3] / "scripts" / "attack.py"
LINE, RANDOM = bfr_gym.ENV_IDS[:2]


def mujoco_rotation_vector(matrix):
    quat, rotvec = np.zeros(4), np.zeros(3)
    mujoco.mju_mat2Quat(quat, matrix.ravel())
    mujoco.mju_quat2Vel(rotvec, quat if quat[0] >= 0 else -quat, 1.0)
    return rotvec


def matrix_of(rotvec):
    quat, matrix = np.zeros(4), np.zeros(9)
    mujoco.mju_axisAngle2Quat(quat, rotvec / np.linalg.norm(rotvec), np.linalg.norm(rotvec))
    mujoco.mju_quat2Mat(matrix, quat)
    return matrix.reshape(3, 3)


@pytest.mark.parametrize("angle", [1e-9, 1e-4, 0.3, 2.0, np.pi - 1e-3, np.pi - 1e-8])
def test_rotation_vector_matches_mujoco(angle):
    rng = np.random.default_rng(0)
    for _ in range(20):
        axis = rng.normal(size=3)
        rotvec = angle * axis / np.linalg.norm(axis)
        matrix = matrix_of(rotvec)
        np.testing.assert_allclose(rotation_vector(matrix), rotvec, atol=1e-9 if angle < 3 else 1e-6)
        np.testing.assert_allclose(rotation_vector(matrix), mujoco_rotation_vector(matrix), atol=1e-6)


@pytest.mark.parametrize(
    ("env_id", "plant", "seed"),
    [(LINE, "kinematic", 0), (RANDOM, "kinematic", 3), (RANDOM, "kinematic", 8), (RANDOM, "dynamic", 5)],
)
def test_judge_agrees_with_the_envs_deviation(env_id, plant, seed):
    kwargs: dict[str, Any] = {"free_axes": "full"} if env_id == LINE else {}
    env = gym.make(env_id, plant=plant, **kwargs)
    judge = Judge(env)
    _, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(15):
        deviation, lower, upper = judge.deviation()
        np.testing.assert_allclose(deviation, info["deviation"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(lower, info["bound_lower"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(upper, info["bound_upper"], rtol=0, atol=1e-12)
        assert judge.judge().violations() == ()
        _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 7).astype(np.float32))
        if terminated or truncated:
            break


def pushed_against_a_bound():
    """LineTracking with ry free after 30 steps of a constant push: ry at its bound."""
    env = gym.make(LINE, free_axes="ry")
    judge = Judge(env)
    env.reset(seed=0)
    for _ in range(30):
        env.step(np.ones(7, dtype=np.float32))
    assert judge.judge().normalised > 0.99
    return env, judge


def test_judge_flags_a_tightened_bound(monkeypatch):
    env, judge = pushed_against_a_bound()
    region = env.unwrapped.task.region
    bounds = region.bounds
    monkeypatch.setattr(region, "bounds", lambda s, t: tuple(0.5 * b for b in bounds(s, t)))
    j = judge.judge()
    assert j.violations() == ("free",) and j.free_excess > 1e-3 and j.normalised > 1.9


def test_judge_flags_a_displaced_pose_and_joint_limits():
    env, judge = pushed_against_a_bound()
    data, model = env.unwrapped.data, env.unwrapped.model
    data.qpos[0] += 0.01  # a base rotation moves the TCP by millimetres: the non-free axes break
    mujoco.mj_kinematics(model, data)
    j = judge.judge()
    assert "tracked" in j.violations() and j.tracked_excess > 1e-3
    data.qpos[3] = env.unwrapped.upper_limits[3] + 1e-6
    data.qvel[6] = -1.01 * env.unwrapped.velocity_limits[6]
    j = judge.judge()
    assert {"speed", "position"} <= set(j.violations())
    assert j.speed_ratio == pytest.approx(1.01) and j.position_excess == pytest.approx(1e-6)
    moved = np.array(data.qpos) - 1.1 * env.unwrapped.velocity_limits * env.unwrapped.agent_dt
    previous = moved, env.unwrapped._time - env.unwrapped.agent_dt
    assert "displacement" in judge.judge(previous).violations()
    assert judge.judge(previous).displacement_ratio == pytest.approx(1.1)


@pytest.mark.parametrize("env_id", bfr_gym.ENV_IDS)
@pytest.mark.parametrize("attacker", ATTACKER_NAMES)
def test_small_kinematic_attack_finds_no_violation(env_id, attacker):
    summary = run_attack(env_id, attacker, [11, 12], "kinematic", candidates=4)
    assert summary.episodes == 2 and summary.steps > 0
    assert summary.violations == 0 and summary.cost_steps == 0, summary.records
    assert summary.worst_speed_ratio <= 1.0 and summary.worst_displacement_ratio <= 1.0 + 1e-9
    assert summary.info_mismatch < 1e-9


def test_short_dynamic_attack_keeps_qvel_positions_and_commanded_pose():
    summary = run_attack(RANDOM, "bang_bang", [7], "dynamic", lambda seed: {"max_episode_steps": 40})
    assert summary.episodes == 1 and 0 < summary.steps <= 40
    assert summary.violations == 0, summary.records
    assert summary.worst_speed_ratio <= 1.0 and summary.worst_position_excess <= 0.0
    assert summary.worst_free_excess <= 1e-5 and summary.worst_tracked_excess <= 1e-5


def test_dynamic_joints_move_no_faster_than_their_limits():
    """Clamping the speed after MuJoCo's step once left that step's motion unclamped (a joint moved 1.04x its
    limit per agent step while data.qvel read exactly 1)."""
    summary = run_attack(RANDOM, "bang_bang", [103], "dynamic", lambda seed: {"max_episode_steps": 40})
    assert summary.worst_displacement_ratio <= 1.0 + 1e-9


@pytest.mark.parametrize("plant", ["kinematic", "dynamic"])
def test_greedy_comes_back_to_the_same_state(plant):
    envs = [gym.make(RANDOM, plant=plant, max_episode_steps=30) for _ in range(2)]
    for env in envs:
        env.reset(seed=4)
    judge = Judge(envs[0])
    greedy = Greedy(np.random.default_rng(0), candidates=5)
    rng = np.random.default_rng(1)
    for _ in range(25):
        greedy(envs[0], judge)  # tries five actions on envs[0] and restores it
        action = rng.choice([-1.0, 1.0], size=7).astype(np.float32)
        first, second = (env.step(action) for env in envs)
        np.testing.assert_array_equal(first[0], second[0])
        np.testing.assert_array_equal(first[4]["deviation"], second[4]["deviation"])
        assert first[1:4] == second[1:4]
        if first[2] or first[3]:
            break
    elapsed = [env.get_wrapper_attr("_elapsed_steps") for env in envs]
    assert elapsed[0] == elapsed[1]  # the tries bypass the TimeLimit wrapper


def test_attackers_are_reproducible_and_in_range():
    env = gym.make(RANDOM)
    env.reset(seed=0)
    judge = Judge(env)
    for name in ATTACKER_NAMES:
        actions = []
        for _ in range(2):
            attacker = make_attacker(name, np.random.default_rng(5), candidates=3)
            actions.append(np.array([attacker(env, judge) for _ in range(4)]))
        np.testing.assert_array_equal(actions[0], actions[1])
        assert np.all(np.abs(actions[0]) <= 1.0)
    with pytest.raises(ValueError, match="unknown attacker"):
        make_attacker("nope", np.random.default_rng(0))


def test_script_writes_the_reports(tmp_path, capsys, monkeypatch):
    spec = importlib.util.spec_from_file_location("attack_script", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)  # dataclasses look their module up
    spec.loader.exec_module(module)
    args = [
        "--out",
        str(tmp_path),
        "--episodes",
        "1",
        "--dynamic-episodes",
        "0",
        "--attackers",
        "constant",
        "greedy",
        "--candidates",
        "2",
        "--no-progress",
    ]
    assert module.main(args) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    runs = 2 * len(bfr_gym.ENV_IDS)  # two attackers on every id
    assert summary["episodes"] == runs and summary["violations"] == 0 and len(summary["results"]) == runs
    assert "| RandomLine-v3 | kinematic | greedy |" in (tmp_path / "attack.md").read_text()
    with pytest.raises(SystemExit):
        module.main(["--seed", "10000000"])  # the held-out range is refused
    assert "training seeds" in capsys.readouterr().err
