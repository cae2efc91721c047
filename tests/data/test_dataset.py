"""The keypose dataset: the sample schema, actions and sub-goals, the quaternion convention,
lazy loading and the cache, training randomness, stats, batching, bad input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation
from torch.utils.data import DataLoader

from gravmad_core.data import dataset as D
from gravmad_core.data.episodes import EpisodeReader, write_episode
from gravmad_core.foundation.context import Plan, SubGoal
from gravmad_core.geometry.rotations import rot6d_to_matrix
from gravmad_core.geometry.workspace import WORKSPACE, WorkspaceBounds
from gravmad_core.gravmap.config import voxel_size, world_to_voxel
from gravmad_core.keyposes import Segmentation, segment_episode
from sim_bridge.expert import ExpertRunner
from sim_bridge.recording import record_episode
from sim_bridge.world.world import World

CASES = (("push_buttons", 20), ("meat_off_grill", 0), ("open_drawer", 1))


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    folder = tmp_path_factory.mktemp("demos")
    world, runner = World(("front",), 64), ExpertRunner()
    episodes = []
    try:
        for i, (task, variation) in enumerate(CASES):
            episode, why = record_episode(world, runner, task, variation, 2)
            assert episode is not None, why
            write_episode(folder / f"episode_{i:05d}.npz", episode)
            episodes.append(episode)
    finally:
        world.close()
        runner.close()
    return folder, episodes


@pytest.fixture()
def dataset(recordings):
    return D.KeyposeDataset([recordings[0]], train=False)


def test_sample_schema(dataset):
    cfg = dataset.config
    shapes = {D.POINTS: (cfg.num_points, 3), D.COLORS: (cfg.num_points, 3), D.PROPRIO: (cfg.history, 8),
              D.ACTION_POSITION: (3,), D.ACTION_QUAT: (4,), D.ACTION_ROT6D: (6,), D.ACTION_OPEN: (1,),
              D.SUBGOAL_POSITION: (3,), D.SUBGOAL_OPEN: (1,), D.SUBGOAL_INITIAL: (1,), D.GRAVMAP: (1024, 5),
              D.GRAVMAP_TARGET: (3,)}
    for i in (0, len(dataset) - 1):
        s = dataset[i]
        assert set(s) == set(shapes) | {D.INSTRUCTION, D.TASK, D.EPISODE, D.FRAME}
        for key, shape in shapes.items():
            assert s[key].shape == shape and s[key].dtype == np.float32, key
        assert WORKSPACE.contains(s[D.POINTS]).all()
        assert 0.0 <= s[D.COLORS].min() and s[D.COLORS].max() <= 1.0 and s[D.COLORS].max() > 0.1
        assert isinstance(s[D.INSTRUCTION], str) and s[D.INSTRUCTION]


def test_actions_and_subgoals_follow_the_keyposes(dataset, recordings):
    _, episodes = recordings
    i = 0
    for episode in episodes:
        low = episode.low_dim
        seg = segment_episode(low["gripper_open"], low["joint_velocities"], low["touch_force"], episode.meta["kind"])
        for j, frame in enumerate(seg.keyframes):
            s = dataset[i]
            a, sg = seg.keyposes[j], seg.subgoal_for(frame)
            assert s[D.FRAME] == frame and s[D.TASK] == episode.meta["task"]
            np.testing.assert_allclose(s[D.ACTION_POSITION], low["ee_position"][a], atol=1e-6)
            assert s[D.ACTION_OPEN][0] == low["gripper_open"][a]
            np.testing.assert_allclose(s[D.SUBGOAL_POSITION], low["ee_position"][sg], atol=1e-6)
            assert s[D.SUBGOAL_OPEN][0] == low["gripper_open"][sg]
            assert s[D.SUBGOAL_INITIAL][0] == low["gripper_open"][frame]
            np.testing.assert_allclose(s[D.PROPRIO][-1, :3], low["ee_position"][frame], atol=1e-6)
            i += 1
    assert i == len(dataset)
    first = dataset[0][D.PROPRIO]
    np.testing.assert_array_equal(first, np.repeat(first[-1:], len(first), axis=0))  # padded at the start


def test_quaternion_convention_is_xyzw(dataset, recordings):
    """Actions keep the recordings' xyzw order (PyBullet's, scipy's). A press is top-down:
    the hand's z axis points at the table, which a wxyz reading would not give."""
    _, episodes = recordings
    low = episodes[0].low_dim  # push_buttons: the second keypose is a press, straight down
    s = dataset[1]
    q = s[D.ACTION_QUAT]
    recorded = low["ee_orientation"][dataset[2][D.FRAME]]
    assert q[3] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-5
    assert min(np.abs(q - recorded).max(), np.abs(q + recorded).max()) < 1e-5  # same rotation, one sign
    z_axis = Rotation.from_quat(q).as_matrix()[:, 2]
    np.testing.assert_allclose(z_axis, [0, 0, -1], atol=1e-2)
    as_wxyz = Rotation.from_quat(np.roll(q, -1)).as_matrix()[:, 2]  # the classic bug
    assert np.linalg.norm(as_wxyz - [0, 0, -1]) > 0.5
    R6 = rot6d_to_matrix(torch.as_tensor(s[D.ACTION_ROT6D], dtype=torch.float64)).numpy()
    np.testing.assert_allclose(R6, Rotation.from_quat(q).as_matrix(), atol=1e-5)


def test_gravmap_offsets_only_in_training(recordings):
    folder, _ = recordings
    evaluation = D.KeyposeDataset([folder], train=False)
    train = D.KeyposeDataset([folder], train=True)
    s = evaluation[0]
    lowest = s[D.GRAVMAP][np.argmin(s[D.GRAVMAP][:, 3]), :3]
    np.testing.assert_array_equal(world_to_voxel(lowest, WORKSPACE, evaluation.config.gravmap),
                                  world_to_voxel(s[D.SUBGOAL_POSITION], WORKSPACE, evaluation.config.gravmap))
    np.testing.assert_array_equal(evaluation[0][D.GRAVMAP], s[D.GRAVMAP])
    np.testing.assert_array_equal(s[D.GRAVMAP_TARGET], s[D.SUBGOAL_POSITION])  # no offset in evaluation
    cfg = evaluation.config.gravmap
    maps, moved = [], []
    for epoch in (0, 0, 1, 2, 3):
        train.set_epoch(epoch)
        sample = train[0]
        maps.append(sample[D.GRAVMAP])
        # The map's target: the sub-goal moved by whole voxels, at the map's lowest-cost voxel.
        steps = (sample[D.GRAVMAP_TARGET] - sample[D.SUBGOAL_POSITION]) / voxel_size(WORKSPACE, cfg)
        np.testing.assert_allclose(steps, np.round(steps), atol=1e-3)
        assert np.abs(steps).max() <= cfg.offset_range + 1e-3
        lowest = sample[D.GRAVMAP][np.argmin(sample[D.GRAVMAP][:, 3]), :3]
        np.testing.assert_array_equal(world_to_voxel(lowest, WORKSPACE, cfg),
                                      world_to_voxel(sample[D.GRAVMAP_TARGET], WORKSPACE, cfg))
        moved.append(np.abs(steps).max() > 0.5)
    np.testing.assert_array_equal(maps[0], maps[1])  # (seed, epoch, index) decides
    assert len({m.tobytes() for m in maps[1:]}) > 1 and any(moved)  # and epochs differ


def test_transforms_run_in_training_only(recordings):
    folder, _ = recordings
    seen = []

    def jitter(sample, rng):
        seen.append(rng)
        sample[D.POINTS] = sample[D.POINTS] + rng.normal(0, 0.001, sample[D.POINTS].shape).astype(np.float32)
        return sample

    train = D.KeyposeDataset([folder], train=True, transforms=[jitter])
    plain = D.KeyposeDataset([folder], train=False, transforms=[jitter])
    assert not np.array_equal(train[3][D.POINTS], plain[3][D.POINTS])
    assert len(seen) == 1 and isinstance(seen[0], np.random.Generator)


def test_lazy_loading_and_the_cache(recordings, tmp_path, monkeypatch):
    folder, _ = recordings
    cache = tmp_path / "cache"
    first = D.KeyposeDataset([folder], cache_dir=cache, train=False)
    assert not cache.exists()  # nothing built until a sample is asked for
    a = first[len(first) - 1]
    assert len(list(cache.glob("*.npz"))) == 1  # only that episode
    first[0]
    assert len(list(cache.glob("*.npz"))) == 2

    def no_build(self, e):
        raise AssertionError("rebuilt an episode that is cached")

    monkeypatch.setattr(D.KeyposeDataset, "_build", no_build)
    second = D.KeyposeDataset([folder], cache_dir=cache, train=False)
    b = second[len(second) - 1]
    for key in (D.POINTS, D.COLORS, D.GRAVMAP, D.ACTION_POSITION):
        np.testing.assert_array_equal(a[key], b[key])
    other = D.KeyposeDataset([folder], replace(D.DatasetConfig(), num_points=512), cache_dir=cache, train=False)
    with pytest.raises(AssertionError, match="rebuilt"):  # another config does not reuse the files
        other[0]


def test_per_task_bounds_crop_the_cloud(recordings):
    folder, _ = recordings
    box = WorkspaceBounds((0.2, -0.4, -0.02), (0.8, 0.4, 0.5))
    ds = D.KeyposeDataset([folder], replace(D.DatasetConfig(), bounds={"push_buttons": box}), train=False)
    s = ds[0]
    assert s[D.TASK] == "push_buttons" and box.contains(s[D.POINTS]).all()
    xyz = s[D.GRAVMAP][:, :3]  # float32: the border voxels may sit an ulp outside
    assert np.all(xyz >= np.array(box.lower) - 1e-6) and np.all(xyz <= np.array(box.upper) + 1e-6)
    assert xyz[:, 2].max() < 0.51


def test_stats_round_trip_and_mismatch(dataset, tmp_path):
    stats = dataset.stats()
    assert stats["samples"] == len(dataset) and set(stats["keys"]) == set(D.STATS_KEYS)
    pos = stats["keys"][D.ACTION_POSITION]
    assert all(lo <= m <= hi for lo, m, hi in zip(pos["min"], pos["mean"], pos["max"]))
    path = tmp_path / "stats.json"
    D.write_stats(path, stats)
    assert D.read_stats(path) == stats
    broken = dict(stats, keys={k: v for k, v in stats["keys"].items() if k != D.ACTION_ROT6D})
    D.write_stats(path, broken)
    with pytest.raises(D.DatasetError, match="action.rot6d"):
        D.read_stats(path)
    D.write_stats(path, dict(stats, version=99))
    with pytest.raises(D.DatasetError, match="version"):
        D.read_stats(path)


def test_batches_collate(dataset):
    batch = next(iter(DataLoader(dataset, batch_size=8, shuffle=False)))
    assert batch[D.POINTS].shape == (8, dataset.config.num_points, 3)
    assert batch[D.GRAVMAP].shape == (8, 1024, 5) and batch[D.GRAVMAP].dtype == torch.float32
    assert len(batch[D.INSTRUCTION]) == 8 and batch[D.FRAME].shape == (8,)


def test_bad_input(recordings, tmp_path):
    folder, episodes = recordings
    with pytest.raises(D.DatasetError, match="no such"):
        D.KeyposeDataset([tmp_path / "nowhere"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(D.DatasetError, match="no episode files"):
        D.KeyposeDataset([tmp_path / "empty"])
    with pytest.raises(D.DatasetError, match="camera 'wrist'"):
        D.KeyposeDataset([folder], replace(D.DatasetConfig(), camera="wrist"))
    arrays = {k: v for k, v in episodes[0].arrays().items() if k != "low_dim.touch_force"}
    np.savez(tmp_path / "episode_00000.npz", **arrays)
    with pytest.raises(D.DatasetError, match="no touch data"):
        D.KeyposeDataset([tmp_path / "episode_00000.npz"])
    with EpisodeReader(folder / "episode_00000.npz") as r:
        assert r.meta["task"] == "push_buttons"
    with pytest.raises(IndexError):
        D.KeyposeDataset([folder])[10_000]


def test_damaged_episode_files_are_clear_errors(recordings, tmp_path):
    from gravmad_core.data.episodes import EpisodeFormatError

    _, episodes = recordings
    arrays = episodes[0].arrays()
    (tmp_path / "episode_00000.npz").write_bytes(b"")
    nan = dict(arrays, **{"low_dim.gripper_open": np.full_like(arrays["low_dim.gripper_open"], np.nan)})
    np.savez(tmp_path / "episode_00001.npz", **nan)
    short = dict(arrays, **{"low_dim.joint_velocities": arrays["low_dim.joint_velocities"][:3]})
    np.savez(tmp_path / "episode_00002.npz", **short)
    camera = next(k for k in arrays if k.endswith(".rgb"))
    np.savez(tmp_path / "episode_00003.npz", **dict(arrays, **{camera: arrays[camera][:1, :0]}))
    for name, message in (("episode_00000.npz", "not a readable episode file"),
                          ("episode_00001.npz", "gripper_open holds values that are not finite"),
                          ("episode_00002.npz", "joint_velocities has shape"),
                          ("episode_00003.npz", "rgb has shape")):
        with pytest.raises(EpisodeFormatError, match=message):
            D.KeyposeDataset([tmp_path / name], train=False)[0]


def _subgoal(position, before, at):
    return SubGoal(np.asarray(position, dtype=float), before, at, "", "thing", None, "grasp", at < 0.5)


def test_tracked_subgoals_advance_only_when_a_keypose_reaches_one():
    """One row per keyframe: the sub-goal current when it is observed, after the keyposes before
    it, advanced as the episode loop's tracker advances (region and gripper), the last kept."""
    a, b, c = _subgoal([0.4, 0.0, 0.1], 1.0, 0.0), _subgoal([0.5, 0.2, 0.1], 0.0, 1.0), _subgoal([0.6, 0, 0.1], 1, 1)
    plan = Plan("move it", subgoals=(a, b, c))
    pose = np.zeros((8, 8), dtype=np.float32)
    pose[1, :3], pose[1, 7] = [0.4, 0.0, 0.2], 1.0  # above a: not reached
    pose[2, :3], pose[2, 7] = [0.41, 0.0, 0.1], 0.0  # at a, closed: reached
    pose[3, :3], pose[3, 7] = [0.5, 0.2, 0.1], 0.0  # at b but still closed: not reached
    pose[4, :3], pose[4, 7] = [0.5, 0.2, 0.1], 1.0  # b reached
    pose[5, :3], pose[5, 7] = [0.6, 0.0, 0.1], 1.0  # c reached: done
    pose[6, :3], pose[6, 7] = [0.6, 0.0, 0.2], 1.0
    seg = Segmentation(keyposes=[1, 2, 3, 4, 5, 6, 7], subgoals=[2, 4, 5], touch=np.zeros((8, 2)))
    rows = D.tracked_subgoals(plan, seg, pose)
    assert rows.shape == (7, 5)  # keyframes 0 and keyposes 1..6
    np.testing.assert_allclose(rows[:, :3], [g.position for g in (a, a, b, b, c, c, c)], atol=1e-6)
    np.testing.assert_array_equal(rows[:, 3:], [[0, 1], [0, 1], [1, 0], [1, 0], [1, 1], [1, 1], [1, 1]])


def test_plan_subgoals_condition_samples_as_at_run_time(recordings):
    """subgoals 'plan': each sample's sub-goal is one of the offline planner's sub-goals for the
    demo's starting ground truth, in the plan's order, and its GravMap is built around it with the
    sub-goal's gripper before as its initial openness, as the predictor builds it."""
    folder, episodes = recordings
    planned = D.KeyposeDataset([folder], D.DatasetConfig(subgoals="plan"), train=False)
    demo = D.KeyposeDataset([folder], train=False)
    assert len(planned) == len(demo)
    i = 0
    for episode in episodes:
        goals = D.recorded_plan(episode.meta).subgoals
        order = []
        for _ in range(len(segment_episode(episode.low_dim["gripper_open"], episode.low_dim["joint_velocities"],
                                           episode.low_dim["touch_force"], episode.meta["kind"]).keyframes)):
            s = planned[i]
            k = next(k for k, g in enumerate(goals) if np.allclose(g.position, s[D.SUBGOAL_POSITION], atol=1e-6))
            assert s[D.SUBGOAL_OPEN][0] == goals[k].gripper_at and s[D.SUBGOAL_INITIAL][0] == goals[k].gripper_before
            np.testing.assert_array_equal(s[D.ACTION_POSITION], demo[i][D.ACTION_POSITION])  # only the condition moves
            gen = planned.gravmap_generator(s[D.TASK])
            expected = gen.generate(planned.scene(i), s[D.SUBGOAL_POSITION], goals[k].gripper_at, goals[k].gripper_before)
            np.testing.assert_array_equal(s[D.GRAVMAP], expected)
            order.append(k)
            i += 1
        assert order[0] == 0 and order == sorted(order)
    assert i == len(planned)


def test_a_demo_the_planner_refuses_is_a_clear_error(recordings, tmp_path):
    _, episodes = recordings
    episode = episodes[0]
    write_episode(tmp_path / "episode_00000.npz",
                  replace(episode, meta={**episode.meta, "instruction": "juggle the cabinet"}))
    with pytest.raises(D.DatasetError, match="episode_00000.npz: the offline planner has no sub-goals"):
        D.KeyposeDataset([tmp_path], D.DatasetConfig(subgoals="plan"))
    with pytest.raises(ValueError, match="subgoals must be 'demo' or 'plan'"):
        D.DatasetConfig(subgoals="oracle")
