"""agents/common/files.py: atomic writes and clearing the temporary files of runs that were killed outright."""

import os
import signal
import subprocess
import sys

import pytest

from agents.common.files import remove_stale_temporaries, temporary_path, unused_path, write_atomically
from tests.scripts.support import complete_zip, ended_pid, leave_temporary


def test_temporaries_of_an_ended_process_are_removed_and_this_process_s_kept(tmp_path):
    dead = ended_pid()
    stale = [
        leave_temporary(tmp_path, "summary.json", dead, b'{"half'),
        leave_temporary(tmp_path, "ppo_000000064.zip", dead),  # 0 bytes: killed while opening the archive
        leave_temporary(tmp_path, "best_model.zip", dead, b"PK\x03\x04 cut short"),
        leave_temporary(tmp_path, "train.rrd", dead),  # an empty recording holds nothing
    ]
    mine = temporary_path(tmp_path / "summary.json")
    mine.write_text("{}")
    unrelated = [tmp_path / ".hidden", tmp_path / "notes.tmp.txt", tmp_path / f".x.{dead}.tmp.zip.bak"]
    for path in unrelated:
        path.write_text("mine")
    (tmp_path / "sub").mkdir()
    nested = leave_temporary(tmp_path / "sub", "model.zip", dead)

    leftovers = remove_stale_temporaries(tmp_path)

    assert sorted(left.path for left in leftovers) == sorted(stale)
    assert all(left.kept_as is None for left in leftovers)
    assert not any(path.exists() for path in stale)
    assert mine.read_text() == "{}"
    assert all(path.read_text() == "mine" for path in unrelated)
    assert nested.exists()  # sub-folders are the caller's to name
    assert "removed" in str(leftovers[0])


def test_a_recording_or_a_complete_archive_of_an_ended_process_is_kept_under_a_visible_name(tmp_path):
    dead = ended_pid()
    recording = leave_temporary(tmp_path, "train.rrd", dead, b"RRF2 some chunks")
    archive = leave_temporary(tmp_path, "ppo_000000064.zip", dead)
    complete_zip(archive)
    (tmp_path / f"train_unfinished_{dead}.rrd").write_text("kept earlier")

    leftovers = remove_stale_temporaries(tmp_path)

    kept = {left.path: left.kept_as for left in leftovers}
    assert kept == {
        recording: tmp_path / f"train_unfinished_{dead}_2.rrd",
        archive: tmp_path / f"ppo_000000064_unfinished_{dead}.zip",
    }
    assert (tmp_path / f"train_unfinished_{dead}_2.rrd").read_bytes() == b"RRF2 some chunks"
    assert (tmp_path / f"train_unfinished_{dead}.rrd").read_text() == "kept earlier"
    assert "kept" in str(leftovers[0])


def test_temporaries_of_another_running_process_are_kept(tmp_path):
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        path = leave_temporary(tmp_path, "model.zip", other.pid)
        assert remove_stale_temporaries(tmp_path) == []
        assert path.exists()
    finally:
        other.send_signal(signal.SIGKILL)
        other.wait()
    assert [left.path for left in remove_stale_temporaries(tmp_path)] == [path]


def test_the_cleaner_recognises_the_names_temporary_path_makes(tmp_path):
    path = temporary_path(tmp_path / "best.model.zip")  # a dot inside the stem
    assert f".{os.getpid()}.tmp.zip" in path.name
    dead_name = path.name.replace(f".{os.getpid()}.", f".{ended_pid()}.")
    (tmp_path / dead_name).write_bytes(b"")
    assert [left.path.name for left in remove_stale_temporaries(tmp_path)] == [dead_name]


def test_unused_path_never_picks_a_taken_name(tmp_path):
    target = tmp_path / "best_model_until_000000128.zip"
    assert unused_path(target) == target
    target.write_text("1")
    (tmp_path / "best_model_until_000000128_2.zip").write_text("2")
    assert unused_path(target) == tmp_path / "best_model_until_000000128_3.zip"


def test_an_interrupted_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "summary.json"
    path.write_text("old")

    def write(tmp):
        tmp.write_text("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_atomically(path, write)
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"] and path.read_text() == "old"
