"""Recorded demos as a LeRobot dataset (its v3.0 layout), for LeRobot users to train on our tasks.

What every policy here trains on, one frame per keyframe (the first frame and each keypose,
the frames a recording keeps images of): the front camera as video, the arm's joints and
fingers, the hand's pose, and as the action the next keypose (position, xyzw orientation,
gripper openness; the last frame's is its own pose). Keyframes are not evenly spaced in time:
timestamps are frame_index / fps as LeRobot wants them (fps = KEYFRAME_FPS, a nominal rate),
and `observation.time_s` keeps each keyframe's time in the episode.

Layout (huggingface/lerobot, CODEBASE_VERSION v3.0): meta/info.json, meta/stats.json,
meta/tasks.parquet, meta/episodes/chunk-000/file-000.parquet, data/chunk-000/file-000.parquet,
videos/<key>/chunk-000/file-000.mp4 (every episode's frames in one H.264 file through PyAV;
LeRobot's default, SVT-AV1, sets its calling thread to real-time priority when run as root,
which every thread and child process after it inherits: seen starving a whole test suite).
Written into a temporary folder and renamed: a dataset folder is whole or absent.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..fileio import replace_folder
from .episodes import EpisodeReader

CODEBASE_VERSION = "v3.0"
KEYFRAME_FPS = 10
CAMERA = "front"
VIDEO_KEY = f"observation.images.{CAMERA}"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
JOINT_NAMES = [*(f"panda_joint{i}" for i in range(1, 8)), "panda_finger_joint1", "panda_finger_joint2"]
POSE_NAMES = ["x", "y", "z", "qx", "qy", "qz", "qw", "gripper_open"]
VIDEO = {"vcodec": "libx264", "pix_fmt": "yuv420p", "g": 2, "crf": 23}  # h264: one of LeRobot's codecs


class ExportError(ValueError):
    """Demos that cannot be exported, with the reason."""


@dataclass(frozen=True)
class ExportSummary:
    episodes: int
    frames: int
    tasks: int
    features: list[str]


def _episode_frames(reader: EpisodeReader) -> dict[str, np.ndarray]:
    """The keyframes of one episode: state, pose, action, time, images."""
    k = np.asarray(reader.image_frames, dtype=int)
    pose = np.concatenate([reader.low_dim("ee_position"), reader.low_dim("ee_orientation"),
                           reader.low_dim("gripper_open")[:, None]], axis=1)[k]
    return {
        "observation.state": np.concatenate([reader.low_dim("joint_positions"), reader.low_dim("finger_positions")],
                                            axis=1)[k].astype(np.float32),
        "observation.ee_pose": pose.astype(np.float32),
        "action": np.concatenate([pose[1:], pose[-1:]]).astype(np.float32),
        "observation.time_s": reader.low_dim("time")[k].astype(np.float32),
        "images": reader.image(CAMERA, "rgb"),
    }


def _stats(values: np.ndarray) -> dict[str, list]:
    """Per component over the frames; a scalar feature's as a list of one, as LeRobot keeps them."""
    values = values.reshape(len(values), -1)
    return {name: getattr(values, name)(axis=0).tolist() for name in ("min", "max", "mean", "std")} | \
        {"count": [len(values)]}


def _image_stats(images: np.ndarray) -> dict[str, list]:
    """Per channel, in 0..1, shaped (3, 1, 1) as LeRobot keeps image statistics."""
    x = images.reshape(-1, 3).astype(np.float64) / 255.0
    return {name: [[[v]] for v in value] for name, value in
            (("min", x.min(0)), ("max", x.max(0)), ("mean", x.mean(0)), ("std", x.std(0)))} | {"count": [len(images)]}


def _write_video(path: Path, frames: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as container:
        stream = container.add_stream(VIDEO["vcodec"], rate=KEYFRAME_FPS)
        stream.width, stream.height = frames.shape[2], frames.shape[1]
        stream.pix_fmt = VIDEO["pix_fmt"]
        stream.options = {"g": str(VIDEO["g"]), "crf": str(VIDEO["crf"])}
        for frame in frames:
            container.mux(stream.encode(av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format="rgb24")))
        container.mux(stream.encode())


def export_lerobot(episode_files: Sequence[str | os.PathLike], out: str | os.PathLike,
                   robot_type: str = "franka_panda") -> ExportSummary:
    """Write the episodes as a LeRobot v3.0 dataset folder ``out`` (which must not exist)."""
    out = Path(out)
    if out.exists():
        raise ExportError(f"{out} exists already; a dataset is never overwritten")
    if not episode_files:
        raise ExportError("no episode files to export")
    episodes, tasks = [], {}
    for path in episode_files:
        with EpisodeReader(path) as reader:
            frames = _episode_frames(reader)
            instruction = str(reader.meta.get("instruction") or reader.meta["task"])
        if len(frames["images"]) < 1 or frames["images"].ndim != 4 or frames["images"].shape[-1] != 3:
            raise ExportError(f"{path}: no front-camera RGB frames to export")
        if episodes and frames["images"].shape[1:] != episodes[0]["images"].shape[1:]:
            raise ExportError(f"{path}: images of {frames['images'].shape[1:]}, the first episode's are "
                              f"{episodes[0]['images'].shape[1:]}")
        frames["task_index"] = tasks.setdefault(instruction, len(tasks))
        frames["task"] = instruction
        episodes.append(frames)

    lengths = [len(e["action"]) for e in episodes]
    starts = np.concatenate([[0], np.cumsum(lengths)])
    vector_keys = ("observation.state", "observation.ee_pose", "action", "observation.time_s")
    columns = {key: np.concatenate([e[key] for e in episodes]) for key in vector_keys}
    images = np.concatenate([e["images"] for e in episodes])
    frame_index = np.concatenate([np.arange(n) for n in lengths])
    data = pa.table({
        **{key: pa.array(list(columns[key])) if columns[key].ndim > 1 else pa.array(columns[key])
           for key in vector_keys},
        "timestamp": pa.array((frame_index / KEYFRAME_FPS).astype(np.float32)),
        "frame_index": pa.array(frame_index.astype(np.int64)),
        "episode_index": pa.array(np.repeat(np.arange(len(episodes)), lengths).astype(np.int64)),
        "index": pa.array(np.arange(starts[-1], dtype=np.int64)),
        "task_index": pa.array(np.repeat([e["task_index"] for e in episodes], lengths).astype(np.int64)),
    })
    h, w = images.shape[1:3]
    vector_feature = {"observation.state": JOINT_NAMES, "observation.ee_pose": POSE_NAMES, "action": POSE_NAMES}
    features = {
        **{key: {"dtype": "float32", "shape": [len(names)], "names": names} for key, names in vector_feature.items()},
        "observation.time_s": {"dtype": "float32", "shape": [1], "names": None},
        VIDEO_KEY: {"dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channels"],
                    "info": {"video.height": h, "video.width": w, "video.codec": "h264",
                             "video.pix_fmt": VIDEO["pix_fmt"], "video.is_depth_map": False,
                             "video.fps": KEYFRAME_FPS, "video.channels": 3, "has_audio": False}},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        **{key: {"dtype": "int64", "shape": [1], "names": None}
           for key in ("frame_index", "episode_index", "index", "task_index")},
    }
    info = {"codebase_version": CODEBASE_VERSION, "robot_type": robot_type, "total_episodes": len(episodes),
            "total_frames": int(starts[-1]), "total_tasks": len(tasks), "chunks_size": 1000,
            "data_files_size_in_mb": 100, "video_files_size_in_mb": 200, "fps": KEYFRAME_FPS,
            "splits": {"train": f"0:{len(episodes)}"}, "data_path": DATA_PATH, "video_path": VIDEO_PATH,
            "features": features}
    stats = {key: _stats(columns[key]) for key in vector_keys}
    stats[VIDEO_KEY] = _image_stats(images)
    for key in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        stats[key] = _stats(data[key].to_numpy())
    episode_table = pa.table({
        "episode_index": pa.array(np.arange(len(episodes), dtype=np.int64)),
        "tasks": pa.array([[e["task"]] for e in episodes]),
        "length": pa.array(np.asarray(lengths, dtype=np.int64)),
        "data/chunk_index": pa.array(np.zeros(len(episodes), dtype=np.int64)),
        "data/file_index": pa.array(np.zeros(len(episodes), dtype=np.int64)),
        "dataset_from_index": pa.array(starts[:-1].astype(np.int64)),
        "dataset_to_index": pa.array(starts[1:].astype(np.int64)),
        f"videos/{VIDEO_KEY}/chunk_index": pa.array(np.zeros(len(episodes), dtype=np.int64)),
        f"videos/{VIDEO_KEY}/file_index": pa.array(np.zeros(len(episodes), dtype=np.int64)),
        f"videos/{VIDEO_KEY}/from_timestamp": pa.array(starts[:-1] / KEYFRAME_FPS),
        f"videos/{VIDEO_KEY}/to_timestamp": pa.array(starts[1:] / KEYFRAME_FPS),
    })
    task_table = pa.table({"task_index": pa.array(list(tasks.values()), pa.int64()), "task": pa.array(list(tasks))})

    def fill(tmp: Path) -> None:
        for relative, table in ((DATA_PATH.format(chunk_index=0, file_index=0), data),
                                (EPISODES_PATH, episode_table), ("meta/tasks.parquet", task_table)):
            (tmp / relative).parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(table, tmp / relative)
        (tmp / "meta" / "info.json").write_text(json.dumps(info, indent=2))
        (tmp / "meta" / "stats.json").write_text(json.dumps(stats, indent=2))
        _write_video(tmp / VIDEO_PATH.format(video_key=VIDEO_KEY, chunk_index=0, file_index=0), images)

    replace_folder(out, fill)
    return ExportSummary(len(episodes), int(starts[-1]), len(tasks), sorted(features))


__all__ = ["CODEBASE_VERSION", "ExportError", "ExportSummary", "KEYFRAME_FPS", "VIDEO_KEY", "export_lerobot"]
