"""Atomic file writes: a temporary file beside the target, renamed into place once complete, so that an
interrupted or crashed run never leaves a half-written file under the final name."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any


def temporary_path(path: Path) -> Path:
    """A hidden name beside ``path`` unique to this process, with the same suffix (``.zip`` stays ``.zip``)."""
    return path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")


def write_atomically(path: Path, write: Callable[[Path], object]) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it to ``path``.

    On any exception (``KeyboardInterrupt`` included) the temporary file is removed and ``path`` keeps
    its old content.
    """
    tmp = temporary_path(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json(path: Path, value: Any) -> None:
    """``value`` as indented JSON, atomically."""
    text = json.dumps(value, indent=2) + "\n"
    write_atomically(path, lambda tmp: tmp.write_text(text))


def write_text(path: Path, text: str) -> None:
    """``text`` atomically."""
    write_atomically(path, lambda tmp: tmp.write_text(text))
