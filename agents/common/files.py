"""Atomic file writes: a temporary file beside the target, renamed into place once complete, so that an
interrupted or crashed run never leaves a half-written file under the final name.

A run killed outright (SIGKILL, power loss) cannot remove its temporary files; the next run in the same
folder does (:func:`remove_stale_temporaries`).
"""

from __future__ import annotations

import itertools
import json
import os
import re
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

#: ``.{stem}.{pid}.tmp{suffix}``, the names :func:`temporary_path` makes.
_TEMPORARY: Final = re.compile(r"\.(?P<stem>.+)\.(?P<pid>[0-9]+)\.tmp(?P<suffix>\.[^.]+)?")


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


def unused_path(path: Path) -> Path:
    """``path`` if nothing is there, else the first free ``{stem}_2{suffix}``, ``_3``, ...: for keeping an old
    file under another name without replacing a file kept earlier."""
    if not path.exists():
        return path
    for k in itertools.count(2):
        candidate = path.with_name(f"{path.stem}_{k}{path.suffix}")
        if not candidate.exists():
            return candidate
    raise AssertionError("unreachable")


@dataclass(frozen=True)
class Leftover:
    """A temporary file of an ended process: removed, or kept under ``kept_as`` because it holds data."""

    path: Path
    kept_as: Path | None

    def __str__(self) -> str:
        if self.kept_as is None:
            return f"removed {self.path}, a temporary file left by an ended run"
        return f"kept {self.path}, the unfinished file of an ended run, as {self.kept_as}"


def remove_stale_temporaries(folder: Path) -> list[Leftover]:
    """Clear ``folder`` (not its sub-folders) of the temporary files of processes that no longer run.

    A leftover ``.rrd`` recording with content, or a complete ``.zip`` archive, is renamed to
    ``{stem}_unfinished_{pid}{suffix}`` instead: a recording is streamed while a run goes on, so after a kill
    it holds what that run recorded (readable up to the kill) and nothing else does. Every other leftover is
    a write cut short and is removed. Files of running processes, this one included, are not touched.
    """
    leftovers = []
    for path in sorted(folder.glob(".*.tmp*")):
        match = _TEMPORARY.fullmatch(path.name)
        if match is None or not path.is_file() or _is_running(int(match["pid"])):
            continue
        if _holds_data(path):
            kept = unused_path(path.with_name(f"{match['stem']}_unfinished_{match['pid']}{match['suffix'] or ''}"))
            path.rename(kept)
            leftovers.append(Leftover(path, kept))
        else:
            path.unlink(missing_ok=True)
            leftovers.append(Leftover(path, None))
    return leftovers


def _is_running(pid: int) -> bool:
    """Whether a process ``pid`` exists on this machine (when in doubt: yes, so its files are kept)."""
    if pid == os.getpid():
        return True
    if os.name != "posix":
        return True  # no harmless probe: os.kill(pid, 0) would terminate the process on Windows
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OverflowError:
        return False  # beyond any pid the system can give out
    except PermissionError:
        return True  # another user's process
    return True


def _holds_data(path: Path) -> bool:
    if path.suffix == ".rrd":
        return path.stat().st_size > 0
    if path.suffix == ".zip":
        return zipfile.is_zipfile(path)
    return False
