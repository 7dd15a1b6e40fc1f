"""scripts/reproduce_paper.py end to end: outputs, the paper's outcomes, the rerun recording."""

import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from agents.common.files import write_atomically
from tests.scripts.support import ended_pid, leave_temporary

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "scripts" / "reproduce_paper.py"
SCENARIOS = ("none", "ry", "full")
OUTPUTS = {"fig1.png", "fig2.png", "fig3.png", "paper.rrd", "summary.json"}
SUMMARY_KEYS = {
    "completed",
    "aborted_joint",
    "abort_time",
    "max_violation",
    "max_abs_deviation",
    "final_position_error",
    "final_orientation_error",
}
#: Bound caps of the full case per axis index (x, z, rx, ry, rz) [m, rad].
FULL_CAPS = {0: 0.1, 2: 0.05, 3: 0.2, 4: 0.4, 5: 0.6}
TOLERANCE = 1e-5


def run_script(*args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=300
    )


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    leave_temporary(out, "fig1.png", ended_pid(), b"\x89PNG")  # from a killed run
    completed = run_script("--out", str(out))
    return completed, out


@pytest.fixture(scope="module")
def summary(run):
    completed, out = run
    assert completed.returncode == 0, completed.stdout + completed.stderr
    return json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="module")
def entity_paths(run):
    _, out = run
    return {chunk.entity_path for chunk in RrdReader(out / "paper.rrd").stream()}


def test_help_documents_the_options():
    completed = run_script("--help")
    assert completed.returncode == 0, completed.stderr
    for text in ("--out", "runs/paper", "fig1.png", "paper.rrd", "summary.json"):
        assert text in completed.stdout


def test_script_reports_progress_and_a_table(run):
    completed, out = run
    assert completed.returncode == 0, completed.stdout + completed.stderr
    lines = completed.stdout.splitlines()
    for k, name in enumerate(SCENARIOS, start=1):
        assert any(line.startswith(f"[{k}/3] {name}") for line in lines)
        assert any(line.startswith(f"{name} ") and line.rstrip().endswith("same") for line in lines)
    assert {p.name for p in out.iterdir()} == OUTPUTS  # no temporary files left behind, the killed run's neither
    assert "a temporary file left by an ended run" in completed.stdout


def test_summary_schema(summary):
    assert set(summary) == {"tool_length", "q0", "scenarios"}
    assert summary["tool_length"] == pytest.approx(0.12)
    assert len(summary["q0"]) == 7 and all(isinstance(v, float) for v in summary["q0"])
    assert set(summary["scenarios"]) == set(SCENARIOS)
    for entry in summary["scenarios"].values():
        assert set(entry) == SUMMARY_KEYS
        assert isinstance(entry["completed"], bool)
        assert entry["aborted_joint"] is None or isinstance(entry["aborted_joint"], int)
        assert entry["abort_time"] is None or isinstance(entry["abort_time"], float)
        assert (entry["aborted_joint"] is None) == (entry["abort_time"] is None)
        assert len(entry["max_abs_deviation"]) == 6
        for key in ("max_violation", "final_position_error", "final_orientation_error", "max_abs_deviation"):
            assert np.all(np.isfinite(entry[key])) and np.all(np.asarray(entry[key]) >= 0.0)


def test_outcomes_are_the_papers(summary):
    none, ry, full = (summary["scenarios"][name] for name in SCENARIOS)
    assert none["completed"] is False
    assert none["aborted_joint"] == 4
    assert 2.0 < none["abort_time"] < 4.0  # the paper's Fig. 1b: about 3 s into the 8 s motion
    for entry in (ry, full):
        assert entry["completed"] is True
        assert entry["aborted_joint"] is None
        assert entry["max_violation"] <= TOLERANCE
        assert entry["final_position_error"] <= 1e-3
        assert entry["final_orientation_error"] <= 1e-3


def test_deviations_stay_within_the_caps(summary):
    ry = summary["scenarios"]["ry"]["max_abs_deviation"]
    assert ry[4] <= 0.4 + TOLERANCE
    assert ry[4] > 0.1  # the free rotation is actually used
    assert max(v for i, v in enumerate(ry) if i != 4) <= TOLERANCE  # the other directions are tracked
    full = summary["scenarios"]["full"]["max_abs_deviation"]
    for i, cap in FULL_CAPS.items():
        assert full[i] <= cap + TOLERANCE, (i, full[i], cap)
    assert full[1] <= TOLERANCE  # y, the direction towards P2, is not free


@pytest.mark.parametrize("name", ["fig1.png", "fig2.png", "fig3.png"])
def test_figures_are_pngs_of_reasonable_size(run, name):
    data = (run[1] / name).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    assert 800 <= width <= 4000 and 400 <= height <= 3000
    assert 20_000 < len(data) < 5_000_000


@pytest.mark.parametrize("name", SCENARIOS)
def test_recording_has_every_entity(entity_paths, name):
    prefix = f"/paper/{name}"
    expected = {
        "world",
        "world/path",
        "world/robot/links",
        "world/robot/joints",
        "world/tcp",
        "world/tcp_trace",
        "world/target",
        "world/tool_axis/actual",
        "world/tool_axis/desired",
        "joints/q_normalised",
        "joints/limits",
        *(f"deviation/position/{a}" for a in ("x", "y", "z")),
        *(f"deviation/rotation/{a}" for a in ("rx", "ry", "rz")),
    }
    bounds = {
        "none": set(),
        "ry": {"world/bound/tool_axis_arcs"},
        "full": {"world/bound/box", "world/bound/envelope", "world/bound/tool_axis_arcs"},
    }[name]
    present = {path.removeprefix(prefix + "/") for path in entity_paths if path.startswith(prefix + "/")}
    present |= {"world"} if f"{prefix}/world" in entity_paths else set()
    assert expected | bounds <= present
    assert not {p for p in present if p.startswith("world/bound")} - bounds


def test_recording_series_and_blueprint(run):
    reader = RrdReader(run[1] / "paper.rrd")
    assert len(reader.recordings()) == 1
    assert len(reader.blueprints()) == 1
    chunks = reader.stream().filter(content="/paper/none/joints/q_normalised", is_static=False).to_chunks()
    rows = np.concatenate([np.array(c.to_record_batch().column("Scalars:scalars").to_pylist()) for c in chunks])
    assert rows.shape[1] == 7
    assert np.all(np.abs(rows) <= 1.0 + 1e-12)
    assert rows[:, 3].max() == pytest.approx(1.0)  # q4 ends at its limit


def test_interrupted_write_leaves_the_old_file(tmp_path):
    target = tmp_path / "summary.json"
    target.write_text('{"old": true}')

    def crash(tmp: Path) -> None:
        tmp.write_text('{"half')
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_atomically(target, crash)  # what the script writes its outputs with
    assert json.loads(target.read_text()) == {"old": True}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_importing_the_package_does_not_import_rerun():
    code = "import sys, bfr_gym, bfr_gym.case_study; assert 'rerun' not in sys.modules, 'rerun imported'"
    completed = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert completed.returncode == 0, completed.stderr
