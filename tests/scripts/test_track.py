"""scripts/track.py: the dynamic plant's tracking report over the paper's line and held-out tasks."""

import importlib.util
import json
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "track.py"


def load_module():
    spec = importlib.util.spec_from_file_location("track_script", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["track_script"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_reports_every_case_and_writes_the_episodes(tmp_path, capsys):
    result = load_module().main(["--robots", "iiwa14", "--tasks", "1", "--out", str(tmp_path)])
    assert list(result["cases"]) == [
        "bfr_gym/LineTracking-v2 iiwa14 ry", "bfr_gym/LineTracking-v2 iiwa14 full", "bfr_gym/RandomLine-v3 lwr4plus"
    ]  # fmt: skip
    line = result["cases"]["bfr_gym/LineTracking-v2 iiwa14 ry"]
    assert line["steps"] == 200 and line["cost_steps"] == 0 and line["successes"] == 1
    assert all(case["missed_by_cost"] == 0 for case in result["cases"].values())
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["settings"]["env_kwargs"] == {"plant": "dynamic", "feedback": "commanded"}
    assert [e["seed"] for e in saved["episodes"]] == [0, 0, 10_000_000]
    assert "| bfr_gym/LineTracking-v2 iiwa14 ry | 1/1 | 0 of 200 |" in capsys.readouterr().out


def test_bad_arguments_are_refused(tmp_path):
    with pytest.raises(SystemExit):
        load_module().main(["--tasks", "-1", "--out", str(tmp_path)])
    with pytest.raises(SystemExit):
        load_module().main(["--robots", "ur5", "--out", str(tmp_path)])
