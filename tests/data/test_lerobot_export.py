"""Recorded expert demos exported as a LeRobot v3.0 dataset, read back with pyarrow and PyAV
against the format (the lerobot package pins its own torch and is not installed here)."""

from __future__ import annotations

import json
import os

import av
import numpy as np
import pyarrow.parquet as pq
import pytest

from gravmad_core.data.episodes import EpisodeFormatError, EpisodeReader, write_episode
from gravmad_core.data.lerobot import KEYFRAME_FPS, VIDEO_KEY, ExportError, export_lerobot
from sim_bridge.cli import main as gravmad_sim
from sim_bridge.expert import ExpertRunner
from sim_bridge.recording import record_episode
from sim_bridge.world.world import World

CASES = [("push_buttons", 0, 1), ("push_buttons", 1, 2), ("open_drawer", 2, 3)]


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    folder = tmp_path_factory.mktemp("demos")
    world, runner = World(("front",), 64), ExpertRunner()
    try:
        for i, (task, variation, seed) in enumerate(CASES):
            episode, why = record_episode(world, runner, task, variation, seed)
            assert episode is not None, why
            write_episode(folder / f"episode_{i:05d}.npz", episode)
    finally:
        world.close()
        runner.close()
    return folder


def test_demos_export_to_a_lerobot_dataset_that_reads_back(demos, tmp_path) -> None:
    out = tmp_path / "lerobot"
    gravmad_sim(["export", str(demos), "--format", "lerobot", "--out", str(out)])
    readers = [EpisodeReader(p) for p in sorted(demos.glob("episode_*.npz"))]
    lengths = [len(r.image_frames) for r in readers]

    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == KEYFRAME_FPS
    assert (info["total_episodes"], info["total_frames"], info["splits"]) == (3, sum(lengths), {"train": "0:3"})
    assert info["features"][VIDEO_KEY]["shape"] == [64, 64, 3]
    data = pq.read_table(out / info["data_path"].format(chunk_index=0, file_index=0)).to_pydict()
    expected_columns = set(info["features"]) - {VIDEO_KEY}
    assert set(data) == expected_columns
    assert data["index"] == list(range(sum(lengths)))
    episodes = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pydict()
    tasks = pq.read_table(out / "meta" / "tasks.parquet").to_pydict()
    assert episodes["length"] == lengths and info["total_tasks"] == len(tasks["task"])
    for e, reader in enumerate(readers):
        lo, hi = episodes["dataset_from_index"][e], episodes["dataset_to_index"][e]
        assert hi - lo == lengths[e] and data["episode_index"][lo:hi] == [e] * lengths[e]
        assert data["frame_index"][lo:hi] == list(range(lengths[e]))
        assert episodes["tasks"][e] == [reader.meta["instruction"]]
        assert tasks["task"][tasks["task_index"].index(data["task_index"][lo])] == reader.meta["instruction"]
        k = reader.image_frames
        np.testing.assert_allclose(data["observation.state"][lo:hi], np.concatenate(
            [reader.low_dim("joint_positions"), reader.low_dim("finger_positions")], axis=1)[k], atol=1e-6)
        pose = np.asarray(data["observation.ee_pose"][lo:hi])
        np.testing.assert_allclose(pose[:, :3], reader.low_dim("ee_position")[k], atol=1e-6)
        # The action is the next keypose: the next frame's pose; the last frame's is its own.
        np.testing.assert_allclose(np.asarray(data["action"][lo:hi]), np.concatenate([pose[1:], pose[-1:]]))
        assert episodes[f"videos/{VIDEO_KEY}/from_timestamp"][e] == pytest.approx(lo / KEYFRAME_FPS)

    video = out / info["video_path"].format(video_key=VIDEO_KEY, chunk_index=0, file_index=0)
    with av.open(str(video)) as container:
        frames = np.stack([f.to_ndarray(format="rgb24") for f in container.decode(video=0)])
    original = np.concatenate([r.image("front", "rgb") for r in readers])
    assert frames.shape == original.shape
    assert np.abs(frames.astype(int) - original).mean() < 6.0  # H.264 at crf 23: lossy, close
    # The encoder left this process's scheduling alone (SVT-AV1 run as root set it to real time, and
    # every later thread and child process inherited it: a test suite starved).
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
    stats = json.loads((out / "meta" / "stats.json").read_text())
    assert np.asarray(stats[VIDEO_KEY]["mean"]).shape == (3, 1, 1)
    assert stats["observation.state"]["count"] == [sum(lengths)] and len(stats["observation.state"]["mean"]) == 9
    assert len(stats["observation.time_s"]["min"]) == len(stats["frame_index"]["max"]) == 1  # scalars as (1,)
    for r in readers:
        r.close()


def test_bad_input_writes_nothing(demos, tmp_path) -> None:
    good = sorted(demos.glob("episode_*.npz"))
    broken = tmp_path / "episode_00009.npz"
    broken.write_bytes(good[0].read_bytes()[:1000])  # a copy cut short
    with pytest.raises(EpisodeFormatError, match="not a readable episode"):
        export_lerobot([good[1], broken], tmp_path / "out")
    with pytest.raises(ExportError, match="no episode files"):
        export_lerobot([], tmp_path / "out")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episode_00009.npz"]  # no dataset, no temporary
    (tmp_path / "taken").mkdir()
    with pytest.raises(ExportError, match="exists already"):
        export_lerobot(good, tmp_path / "taken")
