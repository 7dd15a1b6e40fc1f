"""scripts/bench.py on a tiny budget: it runs and writes exactly the documented schema (no timing asserts)."""

import json
import subprocess
import sys
from pathlib import Path

import bfr_gym
from tests.scripts.support import ended_pid, leave_temporary

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "bench.py"
KEYS = {
    "controller_step_us",
    "kinematics_floor_us",
    "env_steps_per_s",
    "pusher_v5_steps_per_s",
    "dynamic_steps_per_s",
    "dynamic_vector_steps_per_s",
    "vec_scaling_2",
    "ppo_steps_per_s",
    "ratio_vs_pusher",
    "vector_steps_per_s",
    "vector_ratio_vs_pusher",
    "best_vector_n",
    "reset_ms",
    "ppo_native_steps_per_s",
    "step_parts_us",
    "pusher_v5_step_us",
    "action_sample_us",
    "subproc_ceiling_2",
}
#: Keys holding one value per bfr_gym id, and per id with a native vector env.
PER_ID = {"env_steps_per_s", "ratio_vs_pusher", "reset_ms", "step_parts_us"}
PER_VECTOR_ID = {"vector_steps_per_s", "vector_ratio_vs_pusher", "best_vector_n"}


def test_bench_writes_the_schema(tmp_path):
    leave_temporary(tmp_path, "summary.json", ended_pid(), b'{"half')  # from a killed run
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--out", str(tmp_path), "--budget", "0.05", "--vector-n", "3", "--scan", "2,4"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary) == KEYS
    for key in PER_ID:
        assert set(summary[key]) == set(bfr_gym.ENV_IDS), key
    for key in PER_VECTOR_ID:
        assert set(summary[key]) == set(bfr_gym.NATIVE_VECTOR_IDS), key
    for env_id in bfr_gym.NATIVE_VECTOR_IDS:
        ratio = summary["vector_steps_per_s"][env_id] / summary["pusher_v5_steps_per_s"]
        assert abs(summary["vector_ratio_vs_pusher"][env_id] - ratio) < 1e-9
        n, rate = summary["best_vector_n"][env_id]
        assert n in (2, 4) and rate > 0
    for env_id in bfr_gym.ENV_IDS:
        ratio = summary["env_steps_per_s"][env_id] / summary["pusher_v5_steps_per_s"]
        assert abs(summary["ratio_vs_pusher"][env_id] - ratio) < 1e-9
        assert summary["reset_ms"][env_id] > 0
        parts = summary["step_parts_us"][env_id]
        assert 0 < parts["compiled_us"] < parts["step_us"]
        expected = (summary["pusher_v5_step_us"] + summary["action_sample_us"]) / (
            parts["compiled_us"] + summary["action_sample_us"]
        )
        assert abs(parts["ceiling_vs_pusher"] - expected) < 1e-9
    for key in KEYS - PER_ID - PER_VECTOR_ID:
        assert summary[key] > 0, key
    assert "controller_step_us" in result.stdout and "vec_scaling_2" in result.stdout
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_bench_help_explains_the_options():
    result = subprocess.run([sys.executable, str(SCRIPT), "--help"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0
    assert "--budget" in result.stdout and "--out" in result.stdout and "Pusher-v5" in result.stdout
