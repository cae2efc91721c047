"""ChainedDiffuser (Oracle): the demos' keypose-to-keypose paths, the trajectory diffuser's path
encoding and what it learns, its training through `gravmad train`, and an episode with the
expert's keyposes through `gravmad-sim eval`'s loop."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch
import yaml

from gravmad_core.data import segments as S
from gravmad_core.data.segments import SegmentDataset, resample_path
from gravmad_core.geometry.workspace import WORKSPACE
from gravmad_core.methods import ChainedDiffuserPolicy, OracleKeypose, load_system
from gravmad_core.model.modeling_chained_diffuser import TrajectoryDiffuser, TrajectoryDiffuserConfig
from gravmad_core.model.training import load_train_config, train
from gravmad_core.motion import HOME_Q
from sim_bridge.collect import CollectConfig, collect

TINY = {"hidden": 128, "scene_dim": 16, "time_dim": 16, "horizon": 8}


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec")
    collect(CollectConfig(task="push_buttons", episodes=3, out=root / "push_buttons", image_size=64))
    return root / "push_buttons"


def test_a_path_is_resampled_evenly_along_its_length_ends_kept() -> None:
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 3.0]])  # a stop, then three times as far
    out = resample_path(path, 5)
    assert np.allclose(out, [[0, 0], [1, 0], [1, 1], [1, 2], [1, 3]])
    assert np.allclose(resample_path(np.ones((3, 2)), 4), 1.0)  # a path that does not move


def test_the_path_encoding_round_trips_and_keeps_the_ends_and_the_limits() -> None:
    model = TrajectoryDiffuser(TrajectoryDiffuserConfig(**TINY), WORKSPACE.lower, WORKSPACE.upper)
    q0 = torch.tensor(HOME_Q, dtype=torch.float32)[None]
    q1 = q0 + 0.4
    bend = torch.sin(torch.linspace(0, np.pi, 8))[None, :, None] * torch.tensor([0.3, -0.2, 0, 0, 0.1, 0, 0])
    path = model.straight_line(q0, q1) + bend
    assert torch.allclose(model.decode_path(model.encode_path(path, q0, q1), q0, q1), path, atol=1e-6)
    wild = model.decode_path(torch.full((1, 6 * 7), 1e3), q0, q1)  # far out of range: clamped to the joints' limits
    assert torch.equal(wild[:, 0], q0) and torch.equal(wild[:, -1], q1)
    assert bool((wild <= model.q_upper).all() and (wild >= model.q_lower).all())


def test_the_diffuser_learns_which_scene_asks_for_a_detour() -> None:
    """Two samples with the same start and goal: a scene with a wall (a detour) and an empty one
    (the straight line); the diffused path follows the one its scene asks for."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a model this small: one thread is fastest, and never oversubscribed
    try:
        _learn_a_detour()
    finally:
        torch.set_num_threads(threads)


def _learn_a_detour() -> None:
    torch.manual_seed(0)
    model = TrajectoryDiffuser(TrajectoryDiffuserConfig(**TINY, diffusion_steps=20, fast_sampling_steps=5),
                               WORKSPACE.lower, WORKSPACE.upper)
    q0 = torch.tensor(HOME_Q, dtype=torch.float32)[None].repeat(2, 1)
    q1 = q0 + torch.tensor([0.8, 0, 0, 0, 0, 0, 0])
    line = model.straight_line(q0, q1)
    paths = line.clone()
    paths[0, :, 1] += 0.3 * torch.sin(torch.linspace(0, np.pi, 8))  # the detour
    rng = np.random.default_rng(0)
    empty = rng.uniform(WORKSPACE.lower, WORKSPACE.upper, (64, 3)) * [1, 1, 0]
    wall = np.concatenate([empty[:32], rng.uniform((0.45, -0.3, 0.0), (0.5, 0.3, 0.4), (32, 3))])
    batch = {S.Q_START: q0, S.Q_GOAL: q1, S.GRIPPER_OPEN: torch.ones(2, 1), S.PATH: paths,
             S.POINTS: torch.as_tensor(np.stack([wall, empty]), dtype=torch.float32)}
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-3)
    for _ in range(400):
        loss, _ = model.compute_loss(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    out = model.predict_action(batch, steps=5, generator=torch.Generator().manual_seed(0))["path"]
    assert (out - paths).abs().max() < 0.05
    assert (out[0] - line[0]).abs().max() > 0.25  # the detour, not the line


def test_trained_on_demos_it_follows_the_experts_keyposes_in_an_episode(tmp_path, recordings) -> None:
    from sim_bridge.evaluation import EvalSettings, evaluate

    samples = SegmentDataset([recordings], S.SegmentConfig(num_points=64, horizon=8))
    assert len(samples) >= 6  # every keypose of every demo (push_buttons: several a demo)
    first = samples[0]
    assert np.allclose(first[S.PATH][0], first[S.Q_START]) and np.allclose(first[S.PATH][-1], first[S.Q_GOAL])
    config = tmp_path / "train.yaml"
    config.write_text(yaml.safe_dump({
        "data": [str(recordings)], "out": str(tmp_path / "run"), "policy_preset": "chained_diffuser",
        "policy": TINY, "num_points": 64, "batch_size": 4, "steps": 2, "val_episodes": 1, "val_every": 2,
        "checkpoint_every": 2, "sampling_steps": 2, "warmup_steps": 1}))
    ckpt = train(load_train_config(config))
    rows = list(csv.DictReader(open(tmp_path / "run" / "log.csv")))
    assert rows[-1]["val_path_err_rad"] != "" and 0.0 <= float(rows[-1]["val_path_lt_0.05rad"]) <= 1.0
    system = load_system(ckpt)
    assert isinstance(system, ChainedDiffuserPolicy)
    with pytest.raises(ValueError, match="no oracle keyposes"):
        system.next_keypose(None, None, "", None)
    system.set_oracle([OracleKeypose(np.zeros(3), np.array([0, 0, 0, 1.0]), 1.0, np.asarray(HOME_Q))])
    with pytest.raises(ValueError, match="no joint positions"):
        from gravmad_core.episode import RobotState
        system.next_keypose(None, RobotState(np.zeros(3), np.array([0, 0, 0, 1.0]), 1.0), "", None)

    report = evaluate([str(ckpt)], EvalSettings(("push_buttons",), episodes=1, seeds=1, sampling_steps=2), tmp_path)
    (episode,) = report["models"]["chained_diffuser"]["episodes"]
    # The oracle was given and each keypose's diffused path was followed or refused by the motion
    # port: the episode ends with the task's verdict or at a path that collides, never for want of input.
    assert episode["steps"] >= 1 and not episode["reason"].startswith(("no keypose", "no oracle"))
    assert episode["reason"] in ("success", "step limit") or "the path collides" in episode["reason"]


def test_the_trajectory_diffuser_takes_no_keypose_settings(tmp_path) -> None:
    config = tmp_path / "train.yaml"
    config.write_text(yaml.safe_dump({"data": ["d"], "out": "o", "policy_preset": "chained_diffuser",
                                      "augment": {"shift_m": 0.01}}))
    with pytest.raises(ValueError, match="takes no augment and no gravmap settings"):
        load_train_config(config)
    config.write_text(yaml.safe_dump({"data": ["d"], "out": "o", "policy_preset": "chained_diffuser",
                                      "policy": {"horizon": 2}}))
    with pytest.raises(ValueError, match="horizon must be at least 3"):
        train(load_train_config(config))
