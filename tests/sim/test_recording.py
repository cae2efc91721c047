"""Recording: the episode format, determinism, lazy reading, images at keyposes."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from gravmad_core.data.episodes import (
    LOW_DIM_KEYS, EpisodeFormatError, EpisodeReader, encode_episode, write_episode,
)
from gravmad_core.geometry.pointcloud import depth_to_points
from gravmad_core.keyposes import discover_keyposes
from sim_bridge.expert import ExpertRunner
from sim_bridge.recording import record_episode
from sim_bridge.world.world import World


@pytest.fixture(scope="module")
def rig():
    world, runner = World(("front", "wrist"), image_size=96), ExpertRunner()
    yield world, runner
    world.close()
    runner.close()


def test_same_task_variation_seed_gives_identical_bytes(rig):
    world, runner = rig
    first, _ = record_episode(world, runner, "meat_off_grill", 1, 4)
    record_episode(world, runner, "push_buttons", 21, 2)  # something else in between
    again, _ = record_episode(world, runner, "meat_off_grill", 1, 4)
    other, _ = record_episode(world, runner, "meat_off_grill", 1, 5)
    digest = [hashlib.sha256(encode_episode(e)).hexdigest() for e in (first, again, other)]
    assert digest[0] == digest[1] != digest[2]


def test_fresh_world_and_planner_give_the_same_episode(rig):
    world, runner = rig
    a, _ = record_episode(world, runner, "open_drawer", 2, 3)
    w2, r2 = World(("front", "wrist"), image_size=96), ExpertRunner()
    try:
        b, _ = record_episode(w2, r2, "open_drawer", 2, 3)
    finally:
        w2.close()
        r2.close()
    assert encode_episode(a) == encode_episode(b)


def test_episode_round_trip_and_contents(rig, tmp_path):
    world, runner = rig
    episode, why = record_episode(world, runner, "push_buttons", 20, 0)
    assert episode is not None, why
    path = tmp_path / "episode_00000.npz"
    write_episode(path, episode)
    with EpisodeReader(path) as r:
        meta = r.meta
        assert meta["task"] == "push_buttons" and meta["variation"] == 20 and meta["seed"] == 0
        assert meta["instruction"].count("then") == 1 and meta["success"] is True
        assert "button_red" in {o["name"] for o in meta["objects"]}  # variation 20 starts with red
        T = len(r.low_dim("time"))
        for key in LOW_DIM_KEYS:
            assert r.low_dim(key).shape[0] == T
        assert r.low_dim("joint_positions").shape == (T, 7)
        # Images exactly at frame 0 and the keyposes, which the low-dim data reproduce.
        keyposes = discover_keyposes(r.low_dim("gripper_open"), r.low_dim("joint_velocities"))
        assert keyposes == meta["keyposes"]
        assert r.image_frames.tolist() == sorted({0, *keyposes})
        K = len(r.image_frames)
        assert r.image("front", "rgb").shape == (K, 96, 96, 3)
        assert r.image("wrist", "depth_mm").dtype == np.uint16
        # The stored depth back-projects onto the table (z = 0) where the table is seen.
        depth = r.image("front", "depth_mm")[0] / 1000.0
        seg = r.image("front", "seg")[0]
        points = depth_to_points(depth, np.array(meta["cameras"]["front"]["K"]), r.image("front", "T_base_cam")[0])
        table = (seg & 0xFFFFFF) == 0
        assert np.nanmedian(np.abs(points[table][:, 2])) < 0.003


def test_touch_force_shows_each_press(rig):
    world, runner = rig
    episode, _ = record_episode(world, runner, "push_buttons", 45, 1)  # three presses
    touching = episode.low_dim["touch_force"].sum(axis=1) > 1.0
    onsets = np.count_nonzero(touching[1:] & ~touching[:-1]) + int(touching[0])
    assert onsets == 3


def test_reader_refuses_other_files(tmp_path):
    bad = tmp_path / "episode_00000.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(EpisodeFormatError, match="not a readable episode"):
        EpisodeReader(bad)
