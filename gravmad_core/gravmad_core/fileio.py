"""Atomic file writes: write a temporary file beside the target, then rename.

Temporaries are named `.<target>.<random>.tmp`: a writer killed mid-write leaves one behind,
never a half-written target; `remove_temp_files` clears them on the next run.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

_UMASK = os.umask(0)
os.umask(_UMASK)
_TEMP_SUFFIX = ".tmp"


def temp_file_beside(path: str | os.PathLike) -> tuple[int, str]:
    """A new temporary (fd, name) beside `path`, named as `remove_temp_files` knows them, with
    the permissions a plain new file gets; rename it onto `path` once it is whole."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=_TEMP_SUFFIX)
    os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp makes 0600
    return fd, tmp


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `path` so that readers see the old file or the whole new one."""
    path = Path(path)
    fd, tmp = temp_file_beside(path)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def replace_folder(folder: str | os.PathLike, fill: Callable[[Path], None]) -> None:
    """Replace `folder` by a new one whose files `fill(tmp)` writes into an empty `tmp` folder.

    Readers see the old folder or the whole new one: the files of one version are never mixed
    with another's. Between the two renames only `.<name>.old` holds the old version; a writer
    killed there leaves it for `recover_folder` to put back.
    """
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.", suffix=_TEMP_SUFFIX))
    old = _old_name(folder)
    try:
        os.chmod(tmp, 0o777 & ~_UMASK)  # mkdtemp makes 0700
        fill(tmp)
        for f in tmp.rglob("*"):  # on disk before the rename makes them the current version
            if f.is_file():
                with open(f, "rb") as fh:
                    os.fsync(fh.fileno())
        shutil.rmtree(old, ignore_errors=True)  # a kill during an earlier removal left part of it
        if folder.exists():
            os.replace(folder, old)
        os.replace(tmp, folder)
        shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def recover_folder(folder: str | os.PathLike) -> bool:
    """Finish what a writer killed inside `replace_folder` left: put the old version back when
    the folder is missing, drop it when the new one is in place. True when it was put back."""
    folder, old = Path(folder), _old_name(Path(folder))
    if not old.exists():
        return False
    if folder.exists():
        shutil.rmtree(old)
        return False
    os.replace(old, folder)
    return True


def _old_name(folder: Path) -> Path:
    return folder.with_name(f".{folder.name}.old")


def remove_temp_files(folder: str | os.PathLike) -> list[str]:
    """Remove the temporaries (files and folders) that killed writers left in `folder`; their
    names. Only for a folder with no writer at work (the caller holds it)."""
    removed = []
    for p in sorted(Path(folder).glob(f".*{_TEMP_SUFFIX}")):
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()
        removed.append(p.name)
    return removed


def cached_text_file(text: str, prefix: str, suffix: str) -> str:
    """A content-addressed file under the temp dir holding `text` (written once); its path."""
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = os.path.join(tempfile.gettempdir(), f"{prefix}{digest}{suffix}")
    if not os.path.exists(path):
        atomic_write_bytes(path, text.encode())
    return path


def write_gif(path: str | os.PathLike, frames: list, frame_ms: int = 100) -> None:
    """An endlessly looping GIF of (H, W, 3) uint8 frames, written atomically."""
    import imageio.v3 as iio
    import numpy as np

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, iio.imwrite("<bytes>", np.stack(frames), extension=".gif", duration=frame_ms, loop=0))
