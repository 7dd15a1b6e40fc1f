"""Leftovers of a run killed outright, for the tests of the scripts' clean-up."""

import subprocess
import sys
import zipfile
from pathlib import Path


def ended_pid() -> int:
    """The pid of a process that has ended (a new one's pid could take it again, but not within a test)."""
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


def leave_temporary(folder: Path, name: str, pid: int, content: bytes = b"") -> Path:
    """What ``agents.common.files.temporary_path(folder / name)`` names in process ``pid``, with ``content``."""
    target = folder / name
    path = target.with_name(f".{target.stem}.{pid}.tmp{target.suffix}")
    path.write_bytes(content)
    return path


def complete_zip(path: Path) -> None:
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("data", "{}")
