"""`gravmad train` on real recorded demos: steps, validation, checkpoints, resume, DDP."""

from __future__ import annotations

import csv
import subprocess
import sys

import pytest
import yaml

from gravmad_core.model.checkpoint import load_checkpoint
from gravmad_core.model.training import load_train_config, train
from sim_bridge.collect import CollectConfig, collect

TINY_POLICY = {"token_dim": 60, "num_heads": 2, "fps_tokens": 8, "num_layers": 1, "contrastive_negatives": 2}


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec")
    collect(CollectConfig(task="push_buttons", episodes=3, out=root / "push_buttons", image_size=64))
    return root / "push_buttons"


def write_config(path, recordings, out, steps):
    path.write_text(yaml.safe_dump({
        "data": [str(recordings)], "out": str(out), "policy": TINY_POLICY, "num_points": 128,
        "batch_size": 2, "steps": steps, "val_episodes": 1, "val_every": 2, "checkpoint_every": 2,
        "sampling_steps": 2, "warmup_steps": 1,
    }))
    return path


def test_train_validate_checkpoint_resume(tmp_path, recordings):
    config = write_config(tmp_path / "train.yaml", recordings, tmp_path / "run", steps=3)
    ckpt = train(load_train_config(config))
    policy, meta = load_checkpoint(ckpt)
    assert meta["step"] == 3 and meta["train_config"]["steps"] == 3
    assert "dataset_stats" in meta
    rows = list(csv.DictReader(open(tmp_path / "run" / "log.csv")))
    assert [int(r["step"]) for r in rows] == [1, 2, 3]
    assert rows[1]["val_pos_lt_1cm"] != "" and 0.0 <= float(rows[1]["val_open_acc"]) <= 1.0
    ckpt = train(load_train_config(config, steps=5), resume=True)
    _, meta = load_checkpoint(ckpt)
    assert meta["step"] == 5
    rows = list(csv.DictReader(open(tmp_path / "run" / "log.csv")))
    assert [int(r["step"]) for r in rows] == [1, 2, 3, 4, 5]


def test_a_checkpoint_rolls_out_in_the_simulator(tmp_path, recordings):
    """The evaluation loop: detect, plan, GravMap, policy keypose, motion planner, simulator."""
    from sim_bridge.evaluation import run_episode
    from sim_bridge.expert import ExpertRunner
    from sim_bridge.world.world import World

    from gravmad_core.model.inference import KeyposePredictor

    ckpt = train(load_train_config(write_config(tmp_path / "train.yaml", recordings, tmp_path / "run", steps=1)))
    predictor = KeyposePredictor.from_checkpoint(ckpt, sampling_steps=2)
    world, runner = World(("front",), 64), ExpertRunner()
    try:
        result = run_episode(predictor, world, runner, "push_button_light", 0, 123)
    finally:
        world.close()
        runner.close()
    assert 1 <= result.steps <= 3 and len(result.keypose_ms) == result.steps
    assert result.reason == "success" or result.reason == "step limit" or "unreachable" in result.reason
    assert result.success == (result.reason == "success")


def test_bad_train_config_is_one_clear_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("data: [x]\nout: y\nlearning_rat: 3\n")
    proc = subprocess.run([sys.executable, "-m", "gravmad_core.cli", "train", "--config", str(bad)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "unknown keys ['learning_rat']" in proc.stderr


def test_two_processes_with_torchrun(tmp_path, recordings):
    config = write_config(tmp_path / "train.yaml", recordings, tmp_path / "ddp", steps=2)
    proc = subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
         "-m", "gravmad_core.cli", "train", "--config", str(config)],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    _, meta = load_checkpoint(tmp_path / "ddp" / "checkpoint")
    assert meta["step"] == 2
