"""Atomic writes under SIGKILL: a killed writer leaves the old version or the whole new one, never
a mix, and what it leaves beside them is tidied by the next run."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

from gravmad_core.fileio import atomic_write_bytes, recover_folder, remove_temp_files, replace_folder

# A child that writes argv[1] (a folder named ckpt, else a file) and SIGKILLs itself just before
# or after (argv[3]) the rename onto the name argv[2].
KILLED_AT_A_RENAME = """
import os, signal, sys
from pathlib import Path
from gravmad_core import fileio

real_replace = os.replace
def replace(src, dst):
    at = Path(dst).name == sys.argv[2]
    if at and sys.argv[3] == "before":
        os.kill(os.getpid(), signal.SIGKILL)
    real_replace(src, dst)
    if at:
        os.kill(os.getpid(), signal.SIGKILL)
os.replace = replace

def fill(tmp):
    for name in "abc":
        (tmp / name).write_text("new")

target = Path(sys.argv[1])
fileio.replace_folder(target, fill) if target.name == "ckpt" else fileio.atomic_write_bytes(target, b"new")
"""


def kill_at(target: Path, rename_to: str, when: str) -> None:
    proc = subprocess.run([sys.executable, "-c", KILLED_AT_A_RENAME, str(target), rename_to, when], timeout=60)
    assert proc.returncode == -signal.SIGKILL


def fill_old(tmp: Path) -> None:
    for name in "abc":
        (tmp / name).write_text("old")


def contents(folder: Path) -> dict[str, str]:
    return {p.name: p.read_text() for p in folder.iterdir()}


def test_a_folder_writer_killed_between_its_renames_leaves_the_old_version_to_put_back(tmp_path):
    folder = tmp_path / "ckpt"
    replace_folder(folder, fill_old)
    kill_at(folder, ".ckpt.old", "after")  # the old version moved aside, the new one not yet in place
    assert not folder.exists() and contents(tmp_path / ".ckpt.old") == dict.fromkeys("abc", "old")
    assert recover_folder(folder)
    (temp,) = remove_temp_files(tmp_path)  # the new version's temporary folder
    assert temp.startswith(".ckpt.") and temp.endswith(".tmp")
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt"] and contents(folder) == dict.fromkeys("abc", "old")


def test_a_folder_writer_killed_after_its_renames_leaves_the_new_version(tmp_path):
    folder = tmp_path / "ckpt"
    replace_folder(folder, fill_old)
    kill_at(folder, "ckpt", "after")  # before the old version is removed
    assert contents(folder) == dict.fromkeys("abc", "new")
    assert not recover_folder(folder) and remove_temp_files(tmp_path) == []
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt"]


def test_a_file_writer_killed_before_its_rename_leaves_the_old_file_and_a_temporary(tmp_path):
    target = tmp_path / "log.csv"
    atomic_write_bytes(target, b"old")
    kill_at(target, "log.csv", "before")
    (temp,) = remove_temp_files(tmp_path)
    assert temp.startswith(".log.csv.") and temp.endswith(".tmp")
    assert [p.name for p in tmp_path.iterdir()] == ["log.csv"] and target.read_bytes() == b"old"
