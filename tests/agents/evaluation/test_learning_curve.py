"""The learning-curve figure reads train.py's recorded evaluations and refuses a run without any."""

import json

import pytest

from agents.evaluation.learning_curve import draw, read_curve


def write_run(folder, evaluations):
    folder.mkdir()
    (folder / "summary.json").write_text(json.dumps({"seed": 4, "evaluations": evaluations}))
    return folder


def test_a_run_is_read_and_drawn(tmp_path):
    run = write_run(tmp_path / "a", [{"timesteps": 10, "success_rate": 0.9, "mean_joint_margin": 0.1}])
    assert read_curve(run) == (4, [10], [0.9])
    out = tmp_path / "figure.png"
    draw([run], out, start=0.95)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_run_without_evaluations_is_refused(tmp_path):
    with pytest.raises(ValueError, match="no evaluations"):
        read_curve(write_run(tmp_path / "b", []))
