"""``best_model.zip`` and its record ``best_model.json``: the score that chose it and the validation tasks it was
scored on, so that a resumed run replaces it only with a better evaluation on the same tasks.

The record carries the archive's SHA-256: a record that does not describe the archive beside it (a run killed
between the two writes, a file copied in by hand) counts as no record.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from agents.common.files import unused_path, write_atomically, write_json


@dataclass(frozen=True)
class Validation:
    """What an evaluation's score depends on besides the policy: scores are comparable only when these match.

    The seeds are ``first_seed, first_seed + 1, ...`` (:func:`agents.common.seeds.validation_seeds`).
    """

    env_id: str
    env_kwargs: dict[str, Any]
    first_seed: int
    episodes: int

    def differences(self, other: dict[str, Any]) -> list[str]:
        """``field: ours vs theirs`` for each field in which a recorded ``other`` differs."""
        return [
            f"{name} {value!r} here, {other.get(name)!r} there"
            for name, value in asdict(self).items()
            if other.get(name) != value
        ]


@dataclass(frozen=True)
class Score:
    """An evaluation's result; a higher success rate wins, then a higher mean joint margin."""

    success_rate: float
    mean_joint_margin: float
    timesteps: int

    def as_tuple(self) -> tuple[float, float, int]:
        return (self.success_rate, self.mean_joint_margin, self.timesteps)


def record_path(model: Path) -> Path:
    """Where the record of ``model`` lies: beside it, ``.json`` instead of ``.zip``."""
    return model.with_suffix(".json")


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def previous_score(model: Path, validation: Validation) -> tuple[Score | None, str]:
    """The recorded score of ``model`` if it was scored on ``validation``, else ``None``; and a line saying which.

    Without a file at ``model`` the score is ``None`` and the line empty: there is nothing to keep.
    """
    if not model.is_file():
        return None, ""
    try:
        record = json.loads(record_path(model).read_text())
        score = Score(float(record["success_rate"]), float(record["mean_joint_margin"]), int(record["timesteps"]))
        recorded_sha, recorded_validation = record["sha256"], dict(record["validation"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return None, f"{model} has no readable record {record_path(model).name} ({type(exc).__name__}: {exc})"
    if recorded_sha != sha256(model):
        return None, f"{record_path(model).name} does not describe {model} (its SHA-256 differs)"
    differences = validation.differences(recorded_validation)
    if differences:
        return None, f"{model} was scored on other validation tasks: {'; '.join(differences)}"
    return score, (
        f"{model} so far: success rate {score.success_rate:.3f}, mean joint margin {score.mean_joint_margin:.3f} "
        f"after {score.timesteps:,} steps, on the same validation tasks"
    )


class BestModelFile:
    """Writes ``model`` and its record; before the first write, an existing ``model`` that must not be
    replaced (its score is not comparable) is moved to ``keep_previous_as`` (a free name, with its record).
    """

    def __init__(self, model: Path, validation: Validation, keep_previous_as: Path | None = None) -> None:
        self.model, self.validation, self.keep_previous_as = model, validation, keep_previous_as

    def save(self, write: Callable[[Path], object], score: Score) -> None:
        """``write(tmp)`` writes the archive; then the record, both atomically."""
        if self.keep_previous_as is not None:
            self._keep_previous(self.keep_previous_as)
            self.keep_previous_as = None
        write_atomically(self.model, write)
        record = {**asdict(score), "validation": asdict(self.validation), "sha256": sha256(self.model)}
        write_json(record_path(self.model), record)

    def _keep_previous(self, keep: Path) -> None:
        if not self.model.exists():
            return
        kept = unused_path(keep)
        self.model.replace(kept)
        if record_path(self.model).exists():
            record_path(self.model).replace(unused_path(record_path(kept)))


def for_run(
    out: Path, validation: Validation, resumed: bool, steps_at_start: int
) -> tuple[BestModelFile, Score | None, str]:
    """Where a training run's best model goes (``out/best_model.zip``), the score it must beat, and a line for the
    user (empty when there is nothing to say): on a resumed run, the score of the folder's ``best_model.zip`` if it
    was scored on the same validation tasks (else that file is kept under another name before the run's first
    save); a fresh run keeps an earlier run's file under another name too. No validation episodes: no best."""
    path = out / "best_model.zip"
    if not validation.episodes:
        return BestModelFile(path, validation), None, ""
    if not resumed:
        if not path.exists():
            return BestModelFile(path, validation), None, ""
        earlier = unused_path(out / "best_model_of_an_earlier_run.zip")
        line = f"{path} is from an earlier run; this run first moves it to {earlier.name}"
        return BestModelFile(path, validation, keep_previous_as=earlier), None, line
    score, line = previous_score(path, validation)
    keep = None
    if score is not None:
        line += "; this run replaces it only with a better evaluation"
    elif line:
        keep = unused_path(out / f"best_model_until_{steps_at_start:09d}.zip")
        line += f"; this run keeps its own best and first moves that file to {keep.name}"
    return BestModelFile(path, validation, keep_previous_as=keep), score, line
