"""Training samples for ChainedDiffuser's trajectory diffuser: the demos' joint paths between
consecutive keyposes.

One sample per keyframe of a demo (the observation frames of data/dataset.py: frame 0 and every
keypose but the last), with its path to the next keypose. The keyposes are the ones the keypose
policies train on (keyposes.subgoals.segment_episode). A sample is a dict with these keys:

  POINTS        (N, 3) float32  front-camera point cloud at the keyframe, metres, base frame
  Q_START       (7,) float32    joint positions at the keyframe, rad
  Q_GOAL        (7,) float32    joint positions at the next keypose, rad
  GRIPPER_OPEN  (1,) float32    the gripper's commanded openness along the path (1 open)
  PATH          (H, 7) float32  the recorded joint path from Q_START to Q_GOAL, resampled to H
                                configurations evenly spaced in joint-space arc length
  TASK, EPISODE str; FRAME int  where the sample comes from
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..geometry.workspace import WORKSPACE, WorkspaceBounds
from ..keyposes.subgoals import SubgoalError, segment_episode
from .dataset import DatasetError, scene_points, source_paths, subsample
from .episodes import EpisodeReader

POINTS, Q_START, Q_GOAL, GRIPPER_OPEN, PATH = "points", "q_start", "q_goal", "gripper_open", "path"
TASK, EPISODE, FRAME = "task", "episode", "frame"


@dataclass(frozen=True)
class SegmentConfig:
    camera: str = "front"
    num_points: int = 256
    horizon: int = 16
    bounds: WorkspaceBounds = WORKSPACE
    seed: int = 0

    def __post_init__(self) -> None:
        if self.num_points < 1 or self.horizon < 3:
            raise ValueError("num_points must be positive and horizon at least 3")


def resample_path(path: np.ndarray, horizon: int) -> np.ndarray:
    """(horizon, D) configurations evenly spaced in arc length along the piecewise-linear
    path (M, D), its two ends kept; a path that does not move gives its start repeated."""
    path = np.asarray(path, dtype=np.float64)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    if arc[-1] < 1e-9:
        return np.repeat(path[:1], horizon, axis=0)
    at = np.linspace(0.0, arc[-1], horizon)
    return np.stack([np.interp(at, arc, path[:, j]) for j in range(path.shape[1])], axis=1)


class SegmentDataset:
    """Every keyframe-to-keypose path of the episodes in `sources` (recording folders or files),
    with the scene at its start; observations read on first use and kept in memory."""

    def __init__(self, sources: Sequence[str | Path], config: SegmentConfig = SegmentConfig(),
                 train: bool = True) -> None:
        self.config, self.train = config, train
        self.epoch = 0
        self._samples: list[dict[str, Any]] = []
        self._paths = source_paths(sources)
        if not self._paths:
            raise DatasetError(f"no episode files in {[str(s) for s in sources]}")
        for path in self._paths:
            self._samples += self._index(path)
        self._points: dict[int, np.ndarray] = {}

    def _index(self, path: Path) -> list[dict[str, Any]]:
        with EpisodeReader(path) as r:
            try:
                low = {k: r.low_dim(k) for k in ("gripper_open", "joint_velocities", "joint_positions", "touch_force")}
                image_frames = r.image_frames.tolist()
            except KeyError as e:
                raise DatasetError(f"{path}: missing member {e}") from None
            meta = r.meta
        try:
            seg = segment_episode(low["gripper_open"], low["joint_velocities"], low["touch_force"], meta["kind"])
        except SubgoalError as e:
            raise DatasetError(f"{path}: {e}") from None
        q = low["joint_positions"]
        out = []
        for t, a in zip(seg.keyframes, seg.keyposes):
            if t not in image_frames:
                raise DatasetError(f"{path}: keyframe {t} has no images (recorded with other keypose rules?)")
            out.append({Q_START: q[t].astype(np.float32), Q_GOAL: q[a].astype(np.float32),
                        GRIPPER_OPEN: np.array([low["gripper_open"][min(t + 1, a)]], dtype=np.float32),
                        PATH: resample_path(q[t:a + 1], self.config.horizon).astype(np.float32),
                        TASK: meta["task"], EPISODE: str(path), FRAME: int(t),
                        "_image": image_frames.index(t)})
        return out

    def __len__(self) -> int:
        return len(self._samples)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch  # nothing is drawn per epoch: kept for the training loop's interface

    def _scene(self, i: int) -> np.ndarray:
        if i not in self._points:
            self._load_scenes(self._samples[i][EPISODE])
        return self._points[i]

    def _load_scenes(self, episode: str) -> None:
        """The points of every sample of one episode, its images read once."""
        cfg = self.config
        with EpisodeReader(episode) as r:
            K = np.asarray(r.meta["cameras"][cfg.camera]["K"])
            rgb, depth, poses = (r.image(cfg.camera, key) for key in ("rgb", "depth_mm", "T_base_cam"))
            for j, s in enumerate(self._samples):
                if s[EPISODE] != episode:
                    continue
                k = s["_image"]
                points, colors = scene_points(rgb[k], depth[k] / 1000.0, K, poses[k], cfg.bounds)
                rng = np.random.default_rng([cfg.seed, zlib.crc32(Path(episode).name.encode()), s[FRAME]])
                self._points[j] = subsample(points, colors, cfg.num_points, rng)[0]

    def __getitem__(self, i: int) -> dict[str, Any]:
        if not -len(self) <= i < len(self):
            raise IndexError(f"sample {i} of {len(self)}")
        i %= len(self)
        sample = {k: v for k, v in self._samples[i].items() if k != "_image"}
        sample[POINTS] = self._scene(i)
        return sample

    def stats(self) -> dict[str, Any]:
        """What the checkpoint keeps of its data: samples, tasks, and the largest deviation of a
        path from its straight line (rad), which residual_scale_rad should cover."""
        deviation = max(float(np.abs(s[PATH] - np.linspace(s[Q_START], s[Q_GOAL], len(s[PATH]))).max())
                        for s in self._samples)
        return {"samples": len(self), "tasks": sorted({s[TASK] for s in self._samples}),
                "max_deviation_rad": deviation}
