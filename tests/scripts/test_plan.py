"""scripts/plan.py: the planner over many seeds, its summary and per-task lines."""

import importlib.util
import json
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "plan.py"


def load_module():
    spec = importlib.util.spec_from_file_location("plan_script", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["plan_script"] = module  # the worker pool pickles the module's functions by name
    spec.loader.exec_module(module)
    return module


def test_plans_a_task_eq_13_fails_and_writes_the_summary(tmp_path):
    out = tmp_path / "plan"
    summary = load_module().main(["--seeds", "28", "--workers", "1", "--out", str(out)])  # eq. 13 fails seed 28
    assert summary["success_rate"] == 1.0 and summary["failed"] == [] and summary["tasks"] == 1
    assert json.loads((out / "summary.json").read_text())["success_rate"] == 1.0
    (row,) = [json.loads(line) for line in (out / "plans.jsonl").read_text().splitlines()]
    assert row["seed"] == 28 and row["success"] and row["length"] > 0
