"""The on-disk episode format (version 1): one deterministic .npz (zip) file per episode.

A recording folder holds `dataset.json` (format version, task, cameras; written last, so a
folder without it is a recording that was interrupted) and `episode_NNNNN.npz` files, plus
the writer's `.writer.lock` and `.request.json` (what `gravmad-sim collect --resume` checks).
Each episode file has these members (T = control steps, K = frames with images):

- `meta`: (1,) a JSON string: task, variation, seed, instruction, kind, max_steps, success,
  control_dt, cameras (name -> width, height, K), objects (the ground truth at the start).
- `low_dim.<key>` for LOW_DIM_KEYS: arrays (T, ...) at every control step.
- `image_frames`: (K,) int indices into the T steps that have images (frame 0 and keyposes).
- `<camera>.rgb` (K, H, W, 3) uint8; `<camera>.depth_mm` (K, H, W) uint16 millimetres
  (0 = no return, the RealSense 16UC1 convention); `<camera>.seg` (K, H, W) int32
  (body | (link + 1) << 24); `<camera>.T_base_cam` (K, 4, 4) optical-frame pose.

Files are written to a temporary name and renamed, with fixed zip timestamps, so the same
episode always gives the same bytes. `np.load` reads members lazily.
"""

from __future__ import annotations

import fcntl
import functools
import io
import json
import os
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..fileio import atomic_write_bytes

FORMAT_VERSION = 1
LOW_DIM_KEYS = (
    "time",  # (T,) s since the episode start
    "joint_positions",  # (T, 7) rad
    "joint_velocities",  # (T, 7) rad/s
    "finger_positions",  # (T, 2) m
    "ee_position",  # (T, 3) m, base frame, grasp-target link
    "ee_orientation",  # (T, 4) xyzw
    "gripper_open",  # (T,) commanded: 1 open, 0 closed
    "touch_force",  # (T, 2) N per finger
)
IMAGE_KEYS = ("rgb", "depth_mm", "seg", "T_base_cam")
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


class EpisodeFormatError(ValueError):
    """A file that is not an episode of this format version."""


@dataclass
class Episode:
    meta: dict[str, Any]
    low_dim: dict[str, np.ndarray]
    image_frames: np.ndarray
    images: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)

    def arrays(self) -> dict[str, np.ndarray]:
        out = {"meta": np.array([json.dumps(self.meta, sort_keys=True)])}
        out.update({f"low_dim.{k}": np.asarray(self.low_dim[k]) for k in LOW_DIM_KEYS})
        out["image_frames"] = np.asarray(self.image_frames, dtype=np.int64)
        for cam, data in self.images.items():
            out.update({f"{cam}.{k}": np.asarray(data[k]) for k in IMAGE_KEYS})
        return out


def encode_episode(episode: Episode) -> bytes:
    """The deterministic zip bytes of an episode."""
    missing = [k for k in LOW_DIM_KEYS if k not in episode.low_dim]
    if missing:
        raise EpisodeFormatError(f"episode lacks low-dim keys {missing}")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, array in sorted(episode.arrays().items()):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(array), allow_pickle=False)
            zf.writestr(info, member.getvalue(), compresslevel=6)
    return buf.getvalue()


def write_episode(path: str | os.PathLike, episode: Episode) -> None:
    """Write an episode atomically (temporary file, then rename)."""
    atomic_write_bytes(path, encode_episode(episode))


class EpisodeReader:
    """Lazy access to one episode file: members are read when asked for."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        try:
            self._npz = np.load(self.path, allow_pickle=False)
            self.meta: dict[str, Any] = json.loads(str(self._npz["meta"][0]))
        except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile) as e:  # EOFError: an empty file
            raise EpisodeFormatError(f"{self.path}: not a readable episode file ({e or type(e).__name__})") from e
        if self.meta.get("format_version") != FORMAT_VERSION:
            raise EpisodeFormatError(
                f"{self.path}: format version {self.meta.get('format_version')}, expected {FORMAT_VERSION}"
            )

    def low_dim(self, key: str) -> np.ndarray:
        """(T, ...) low-dimensional member `key`: KeyError when absent, EpisodeFormatError when it
        is not a finite number per frame (a damaged file)."""
        value = self._member(f"low_dim.{key}")
        frames = self._frame_count
        if value.ndim == 0 or len(value) != frames:
            raise EpisodeFormatError(f"{self.path}: low_dim.{key} has shape {value.shape}, expected {frames} frames")
        return value

    @functools.cached_property
    def _frame_count(self) -> int:
        return len(self._member("low_dim.time"))

    @functools.cached_property
    def image_frames(self) -> np.ndarray:
        return self._member("image_frames")

    def image(self, camera: str, key: str) -> np.ndarray:
        """(K, ...) array `key` (one of IMAGE_KEYS) of `camera` at the image frames."""
        value = self._member(f"{camera}.{key}")
        if value.ndim == 0 or len(value) != len(self.image_frames):
            raise EpisodeFormatError(f"{self.path}: {camera}.{key} has shape {value.shape}, "
                                     f"expected {len(self.image_frames)} image frames")
        return value

    def _member(self, name: str) -> np.ndarray:
        try:
            value = self._npz[name]
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
            raise EpisodeFormatError(f"{self.path}: member {name} unreadable ({e})") from e
        if np.issubdtype(value.dtype, np.floating) and not np.isfinite(value).all():
            raise EpisodeFormatError(f"{self.path}: member {name} holds values that are not finite")
        return value

    def close(self) -> None:
        self._npz.close()

    def __enter__(self) -> EpisodeReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def episode_paths(folder: str | os.PathLike) -> list[Path]:
    """The episode files of a recording folder, in order."""
    return sorted(Path(folder).glob("episode_*.npz"))


def episode_path(folder: str | os.PathLike, index: int) -> Path:
    return Path(folder) / f"episode_{index:05d}.npz"


class FolderBusyError(RuntimeError):
    """Another process is writing to the same recording folder."""


@contextmanager
def exclusive_folder(folder: str | os.PathLike) -> Iterator[Path]:
    """Hold the folder's writer lock (released on exit, also when the process dies)."""
    folder = Path(folder)
    lock_path = folder / ".writer.lock"
    fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise FolderBusyError(f"{folder} is being written by another process") from None
        yield folder
    finally:
        os.close(fd)
