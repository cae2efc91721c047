"""Atomic file writes: write a temporary file beside the target, then rename."""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

_UMASK = os.umask(0)
os.umask(_UMASK)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `path` so that readers see the old file or the whole new one."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual permissions
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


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
