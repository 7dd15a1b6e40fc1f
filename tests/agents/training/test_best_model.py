"""agents/training/best_model.py: the record beside best_model.zip, and when an earlier best may be replaced."""

import json

from agents.training.best_model import BestModelFile, Score, Validation, for_run, previous_score, record_path

VALIDATION = Validation("bfr_gym/env-id", {"free_axes": "ry"}, 5_000_000, 3)


def save(folder, content: bytes, score: Score, keep=None) -> BestModelFile:
    best = BestModelFile(folder / "best_model.zip", VALIDATION, keep_previous_as=keep)
    best.save(lambda tmp: tmp.write_bytes(content), score)
    return best


def test_a_saved_best_is_read_back_on_the_same_validation_tasks(tmp_path):
    save(tmp_path, b"model", Score(0.9, 0.15, 64))
    score, line = previous_score(tmp_path / "best_model.zip", VALIDATION)
    assert score == Score(0.9, 0.15, 64)
    assert "success rate 0.900" in line and "same validation tasks" in line
    record = json.loads((tmp_path / "best_model.json").read_text())
    assert record["validation"] == {"env_id": "bfr_gym/env-id", "env_kwargs": {"free_axes": "ry"},
                                    "first_seed": 5_000_000, "episodes": 3}  # fmt: skip


def test_a_best_scored_on_other_tasks_or_without_a_record_is_not_comparable(tmp_path):
    model = tmp_path / "best_model.zip"
    assert previous_score(model, VALIDATION) == (None, "")  # nothing to keep
    save(tmp_path, b"model", Score(0.9, 0.15, 64))
    for other, difference in (
        (Validation("bfr_gym/env-id", {"free_axes": "ry"}, 5_000_000, 300), "episodes 300 here, 3 there"),
        (Validation("bfr_gym/env-id", {}, 5_000_000, 3), "env_kwargs {} here, {'free_axes': 'ry'} there"),
        (Validation("bfr_gym/other-id", {"free_axes": "ry"}, 5_000_000, 3), "env_id 'bfr_gym/other-id' here"),
        (Validation("bfr_gym/env-id", {"free_axes": "ry"}, 6_000_000, 3), "first_seed 6000000 here"),
    ):
        score, line = previous_score(model, other)
        assert score is None and difference in line, line
    model.write_bytes(b"another model")  # the record no longer describes the file
    score, line = previous_score(model, VALIDATION)
    assert score is None and "SHA-256 differs" in line
    record_path(model).unlink()
    score, line = previous_score(model, VALIDATION)
    assert score is None and "no readable record" in line


def test_an_incomparable_best_is_moved_aside_once_before_the_first_save(tmp_path):
    save(tmp_path, b"old", Score(1.0, 0.2, 64))
    (tmp_path / "best_model_until_000000128.zip").write_text("kept by an earlier resume")
    best = save(tmp_path, b"new", Score(0.5, 0.1, 192), keep=tmp_path / "best_model_until_000000128.zip")
    best.save(lambda tmp: tmp.write_bytes(b"newer"), Score(0.6, 0.1, 256))
    assert (tmp_path / "best_model_until_000000128.zip").read_text() == "kept by an earlier resume"
    assert (tmp_path / "best_model_until_000000128_2.zip").read_bytes() == b"old"
    kept_record = json.loads((tmp_path / "best_model_until_000000128_2.json").read_text())
    assert kept_record["success_rate"] == 1.0
    assert (tmp_path / "best_model.zip").read_bytes() == b"newer"
    assert previous_score(tmp_path / "best_model.zip", VALIDATION)[0] == Score(0.6, 0.1, 256)


def test_a_run_keeps_a_best_it_cannot_compare_and_beats_one_it_can(tmp_path):
    """for_run: a fresh run moves an earlier file aside; a resumed run on the same tasks must beat its score;
    without validation episodes there is nothing to say."""
    assert for_run(tmp_path, VALIDATION, resumed=False, steps_at_start=0)[1:] == (None, "")
    save(tmp_path, b"model", Score(0.9, 0.15, 64))
    best, score, line = for_run(tmp_path, VALIDATION, resumed=False, steps_at_start=0)
    assert score is None and best.keep_previous_as == tmp_path / "best_model_of_an_earlier_run.zip"
    assert "from an earlier run" in line
    best, score, line = for_run(tmp_path, VALIDATION, resumed=True, steps_at_start=64)
    assert score == Score(0.9, 0.15, 64) and best.keep_previous_as is None and "only with a better" in line
    other = Validation("bfr_gym/env-id", {}, 5_000_000, 3)
    best, score, line = for_run(tmp_path, other, resumed=True, steps_at_start=64)
    assert score is None and best.keep_previous_as == tmp_path / "best_model_until_000000064.zip"
    assert "other validation tasks" in line
    none = Validation("bfr_gym/env-id", {}, 5_000_000, 0)
    assert for_run(tmp_path, none, resumed=True, steps_at_start=64)[1:] == (None, "")
