"""`gravmad train` on real recorded demos: steps, validation, checkpoints, resume, DDP."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest
import yaml

from gravmad_core.data.episodes import episode_paths
from gravmad_core.geometry.workspace import WORKSPACE
from gravmad_core.model import GravMADPolicy, preset
from gravmad_core.model.checkpoint import load_checkpoint, save_checkpoint
from gravmad_core.model.training import TrainConfig, load_train_config, train
from sim_bridge.collect import CollectConfig, collect

TINY_POLICY = {"token_dim": 60, "num_heads": 2, "fps_tokens": 8, "num_layers": 1, "contrastive_negatives": 2}


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec")
    collect(CollectConfig(task="push_buttons", episodes=3, out=root / "push_buttons", image_size=64))
    return root / "push_buttons"


def write_config(path, recordings, out, steps, **overrides):
    path.write_text(yaml.safe_dump({
        "data": [str(recordings)], "out": str(out), "policy": TINY_POLICY, "num_points": 128,
        "batch_size": 2, "steps": steps, "val_episodes": 1, "val_every": 2, "checkpoint_every": 2,
        "sampling_steps": 2, "warmup_steps": 1, **overrides,
    }))
    return path


def test_train_validate_checkpoint_resume(tmp_path, recordings, capsys):
    config = write_config(tmp_path / "train.yaml", recordings, tmp_path / "run", steps=3, gravmap={"offset_range": 1})
    ckpt = train(load_train_config(config))
    assert f"starting clean in {tmp_path / 'run'}\n" in capsys.readouterr().out
    policy, meta = load_checkpoint(ckpt)
    assert meta["step"] == 3 and meta["train_config"]["steps"] == 3
    assert meta["gravmap"]["offset_range"] == 1 and meta["gravmap"]["maps"] == "full"
    assert "dataset_stats" in meta
    rows = list(csv.DictReader(open(tmp_path / "run" / "log.csv")))
    assert [int(r["step"]) for r in rows] == [1, 2, 3]
    assert rows[1]["val_pos_lt_1cm"] != "" and 0.0 <= float(rows[1]["val_open_acc"]) <= 1.0
    weights = (ckpt / "model.safetensors").read_bytes()
    with pytest.raises(ValueError, match=r"already holds a checkpoint \(step 3\): --resume continues it"):
        train(load_train_config(config, steps=5))  # without --resume: never overwrites a run
    assert (ckpt / "model.safetensors").read_bytes() == weights
    ckpt = train(load_train_config(config, steps=5), resume=True)
    assert f"resuming {tmp_path / 'run'} from its checkpoint at step 3 of 5\n" in capsys.readouterr().out
    _, meta = load_checkpoint(ckpt)
    assert meta["step"] == 5
    rows = list(csv.DictReader(open(tmp_path / "run" / "log.csv")))
    assert [int(r["step"]) for r in rows] == [1, 2, 3, 4, 5]


def _losses(run) -> list[float]:
    return [float(r["loss"]) for r in csv.DictReader(open(run / "log.csv"))]


def _checkpoint_step(run) -> int:
    try:
        return int(json.loads((run / "checkpoint" / "config.json").read_text())["step"])
    except (OSError, ValueError):  # none yet, or being replaced
        return 0


def test_a_killed_run_resumes_with_the_uninterrupted_losses(tmp_path, recordings):
    sizes = dict(steps=20, val_every=100, augment={"shift_m": 0.03, "yaw_deg": 10, "proprio_noise_m": 0.01})
    train(load_train_config(write_config(tmp_path / "whole.yaml", recordings, tmp_path / "whole", **sizes)))
    config = write_config(tmp_path / "killed.yaml", recordings, tmp_path / "killed", **sizes)
    proc = subprocess.Popen([sys.executable, "-m", "gravmad_core.cli", "train", "--config", str(config)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while proc.poll() is None and time.monotonic() < deadline and _checkpoint_step(tmp_path / "killed") < 4:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL, "the run ended before it could be killed"
    killed_at = _checkpoint_step(tmp_path / "killed")
    assert 4 <= killed_at < 20
    train(load_train_config(config), resume=True)
    # The same batches and noise give the same losses to float32 rounding: on some CPUs the
    # BLAS sums in another order from run to run (seen in the 7th digit); a wrong batch or
    # noise after the resume differs by percent.
    assert _losses(tmp_path / "killed") == pytest.approx(_losses(tmp_path / "whole"), rel=1e-4)


def test_a_run_killed_inside_a_checkpoint_save_resumes_from_the_previous_checkpoint(tmp_path, recordings, capsys):
    run = tmp_path / "run"
    config = write_config(tmp_path / "train.yaml", recordings, run, steps=2)
    train(load_train_config(config))
    # What a kill between save_checkpoint's renames leaves (tests/data/test_fileio.py kills one
    # there): the step-2 checkpoint moved aside, the next one in its temporary folder; and a
    # temporary of the log.
    os.replace(run / "checkpoint", run / ".checkpoint.old")
    shutil.copytree(run / ".checkpoint.old", run / ".checkpoint.k1ll3d.tmp")
    (run / ".log.csv.k1ll3d.tmp").write_text("step,lo")
    capsys.readouterr()
    train(load_train_config(config, steps=4), resume=True)
    said = capsys.readouterr().out
    assert f"resuming {run} from its checkpoint at step 2 of 4; put back the checkpoint" in said
    assert "removed the temporary files ['.checkpoint.k1ll3d.tmp', '.log.csv.k1ll3d.tmp']" in said
    assert sorted(p.name for p in run.iterdir()) == ["checkpoint", "log.csv", "tensorboard"]
    assert load_checkpoint(run / "checkpoint")[1]["step"] == 4
    assert [int(r["step"]) for r in csv.DictReader(open(run / "log.csv"))] == [1, 2, 3, 4]


def test_a_save_after_a_kill_while_the_old_checkpoint_was_being_removed(tmp_path):
    policy = GravMADPolicy(preset("gravmad", **TINY_POLICY), WORKSPACE.lower, WORKSPACE.upper)
    save_checkpoint(tmp_path / "checkpoint", policy, extra={"step": 1})
    # Killed inside the removal of the checkpoint it replaced: part of that one is still there.
    (tmp_path / ".checkpoint.old").mkdir()
    (tmp_path / ".checkpoint.old" / "optimizer.pt").write_bytes(b"part of the step-0 optimizer")
    save_checkpoint(tmp_path / "checkpoint", policy, extra={"step": 2})
    assert load_checkpoint(tmp_path / "checkpoint")[1]["step"] == 2
    assert os.listdir(tmp_path) == ["checkpoint"]


def test_an_interrupted_recording_is_not_trained_on(tmp_path, recordings):
    partial = tmp_path / "partial"  # what a killed gravmad-sim collect leaves: episodes, no dataset.json
    partial.mkdir()
    for path in episode_paths(recordings):
        shutil.copy(path, partial)
    with pytest.raises(ValueError, match="no dataset.json, not a complete recording"):
        train(load_train_config(write_config(tmp_path / "train.yaml", partial, tmp_path / "run", steps=1)))


def test_checkpoints_roll_out_and_compare(tmp_path, recordings, monkeypatch):
    """The evaluation loop (detect, plan, GravMap, policy keypose, motion planner, simulator)
    for two checkpoints on the same episodes, and the report: table, ranks, chart, GIF; a
    resumed evaluation takes its episodes from the journal and runs none again."""
    import sim_bridge.evaluation as evaluation
    from sim_bridge.eval_journal import JournalError
    from sim_bridge.evaluation import EvalSettings, evaluate, report_table, write_report

    ckpt = train(load_train_config(write_config(tmp_path / "train.yaml", recordings, tmp_path / "run", steps=1)))
    settings = EvalSettings(("push_button_light",), episodes=1, seeds=1, sampling_steps=2, gif_dir=str(tmp_path / "gifs"))
    report = evaluate([str(ckpt), str(ckpt)], settings, tmp_path / "journaled")
    monkeypatch.setattr(evaluation, "_episode", lambda job: pytest.fail(f"{job} ran again"))
    resumed = evaluate([str(ckpt), str(ckpt)], settings, tmp_path / "journaled", resume=True)
    assert resumed == report
    # The same weights with another policy configuration (here its fast sampler) are another
    # evaluation: not resumed into this one.
    meta = json.loads((ckpt / "config.json").read_text())
    meta["policy"]["fast_sampling_steps"] += 1
    (ckpt / "config.json").write_text(json.dumps(meta))
    with pytest.raises(JournalError, match="other settings or checkpoints"):
        evaluate([str(ckpt), str(ckpt)], settings, tmp_path / "journaled", resume=True)
    assert list(report["models"]) == ["gravmad", "gravmad-2"]
    first, second = report["models"].values()
    (episode,) = first["episodes"]
    assert 1 <= episode["steps"] <= 3 and len(episode["keypose_ms"]) == episode["steps"]
    assert episode["reason"] in ("success", "step limit") or "unreachable" in episode["reason"]
    assert episode["success"] == (episode["reason"] == "success")
    # The same checkpoint on the same seeds: the same outcome, the same (shared) rank.
    assert second["episodes"][0]["success"] == episode["success"] and first["average_rank"] == second["average_rank"] == 1.5
    assert "| gravmad-2 |" in report_table(report)
    assert all(p.stat().st_size > 0 for p in write_report(report, tmp_path / "report"))
    assert len(list((tmp_path / "gifs").glob("gravmad_push_button_light_v0_s10000.gif"))) == 1


def test_bad_train_config_is_one_clear_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("data: [x]\nout: y\nlearning_rat: 3\n")
    proc = subprocess.run([sys.executable, "-m", "gravmad_core.cli", "train", "--config", str(bad)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "unknown keys ['learning_rat']" in proc.stderr
    bad.write_text("data: [x]\nout: y\n")
    proc = subprocess.run([sys.executable, "-m", "gravmad_core.cli", "train", "--config", str(bad), "--preset", "wo_gps"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "unknown policy_preset 'wo_gps'" in proc.stderr, proc.stderr
    for gravmap, message in (({"offset_rang": 1}, "unknown gravmap keys"), ({"maps": "no_cost"}, "policy preset")):
        with pytest.raises(ValueError, match=message):
            TrainConfig(data=["x"], out="y", gravmap=gravmap)
    for augment, message in (({"shift": 0.1}, "unknown augment keys"), ({"yaw_deg": -5}, "yaw_deg must be finite")):
        with pytest.raises(ValueError, match=message):
            TrainConfig(data=["x"], out="y", augment=augment)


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


def test_separate_evaluations_combine_with_ranks():
    from sim_bridge.evaluation import combine_reports

    def report(success: list[float], episodes: int = 5) -> dict:
        tasks = {t: {"success_mean": s} for t, s in zip(("a", "b"), success)}
        protocol = {"tasks": ["a", "b"], "episodes": episodes, "seeds": 1, "sampling_steps": None,
                    "foundation": {"detector": "manual"}}
        return {"protocol": protocol, "models": {"gravmad": {"tasks": tasks}}}

    combined = combine_reports([report([1.0, 0.2]), report([0.5, 0.2]), report([0.0, 0.8])], ["x", "y", "z"])
    assert {k: m["average_rank"] for k, m in combined["models"].items()} == {"x": 1.75, "y": 2.25, "z": 2.0}
    with pytest.raises(ValueError, match="other episodes"):
        combine_reports([report([1.0, 0.2]), report([1.0, 0.2], episodes=6)])
    two = report([1.0, 0.2])
    two["models"]["gravmad-2"] = report([0.0, 0.4])["models"]["gravmad"]
    combined = combine_reports([two, report([0.5, 0.2])], ["x", "y", "z"])
    assert list(combined["models"]) == ["x", "y", "z"] and combined["models"]["y"]["average_rank"] == 2.0
    with pytest.raises(ValueError, match="2 labels for 3 models"):
        combine_reports([two, report([0.5, 0.2])], ["x", "y"])
    # Systems that differ in their detector (GravMAD (Manual) and (SoM)) are compared on the same
    # episodes; each keeps its own, and the combined protocol names none.
    som = report([0.5, 0.5])
    som["protocol"]["foundation"] = {"detector": "som"}
    combined = combine_reports([report([1.0, 0.2]), som], ["manual", "som"])
    assert "foundation" not in combined["protocol"]
    assert [m["foundation"]["detector"] for m in combined["models"].values()] == ["manual", "som"]
    assert combine_reports([report([1.0, 0.2]), report([0.5, 0.2])])["protocol"]["foundation"] == {"detector": "manual"}


def test_reports_average_and_rank_each_task_group():
    from sim_bridge.evaluation import combine_reports, report_table
    from sim_bridge.tasks import TASK_GROUPS, expand_tasks

    tasks = ["open_drawer", "close_jar", "close_drawer"]  # two base tasks, one novel

    def report(success: list[float]) -> dict:
        per_task = {t: {"success_mean": s, "success_std": 0.0} for t, s in zip(tasks, success)}
        protocol = {"tasks": tasks, "episodes": 5, "seeds": 1, "sampling_steps": None, "foundation": {"detector": "manual"}}
        return {"protocol": protocol, "models": {"gravmad": {"tasks": per_task, "average_success": sum(success) / 3}}}

    combined = combine_reports([report([1.0, 0.5, 0.0]), report([0.0, 0.5, 1.0])], ["x", "y"])
    x, y = combined["models"].values()
    assert x["groups"] == {"base": {"success": 0.75, "rank": 1.25}, "novel": {"success": 0.0, "rank": 2.0}}
    assert y["groups"]["novel"] == {"success": 1.0, "rank": 1.0} and y["groups"]["base"]["rank"] == 1.75
    table = report_table(combined)
    assert "| model (base) | open_drawer | close_jar | average | avg. rank |" in table
    assert "| x | 0.0 ± 0.0 | 0.0 | 2.00 |" in table
    assert "| y | 25.0 | 100.0 | 50.0 | 1.50 |" in table  # the groups side by side, then all tasks
    assert expand_tasks(["novel", "close_drawer", "base"]) == TASK_GROUPS["novel"] + TASK_GROUPS["base"]
    with pytest.raises(KeyError, match="no_such_task"):
        expand_tasks(["base", "no_such_task"])


def test_a_run_starts_from_another_checkpoints_weights(tmp_path, recordings, capsys):
    first = train(load_train_config(write_config(tmp_path / "a.yaml", recordings, tmp_path / "a", steps=2)))
    config = write_config(tmp_path / "b.yaml", recordings, tmp_path / "b", steps=1, init_from=str(first), lr=0.0)
    second = train(load_train_config(config))
    assert f"starting clean in {tmp_path / 'b'} from the weights of {first}\n" in capsys.readouterr().out
    # lr 0: the one step leaves the weights where the first run left them.
    assert (second / "model.safetensors").read_bytes() == (first / "model.safetensors").read_bytes()
    other = write_config(tmp_path / "c.yaml", recordings, tmp_path / "c", steps=1, init_from=str(first),
                         policy={**TINY_POLICY, "num_layers": 2})
    with pytest.raises(ValueError, match=r"another configuration \(differs in \['num_layers'\]\)"):
        train(load_train_config(other))
    # The sampler is no part of the weights: a run may start from them with another one.
    fewer = write_config(tmp_path / "d.yaml", recordings, tmp_path / "d", steps=1, init_from=str(first),
                         policy={**TINY_POLICY, "fast_sampling_steps": 2})
    assert json.loads((train(load_train_config(fewer)) / "config.json").read_text())["policy"]["fast_sampling_steps"] == 2


def test_a_report_restricted_to_its_first_episodes_is_the_smaller_evaluations():
    from sim_bridge.evaluation import restrict_report

    def episode(seed_set: int, i: int, success: bool) -> dict:
        return {"task": "open_drawer", "variation": 0, "seed": 10_000 * (seed_set + 1) + i, "success": success,
                "steps": 3, "reason": "success" if success else "step limit", "keypose_ms": [30.0],
                "context_ms": 40.0, "episode_s": 1.0, "limit_refusals": 0}

    # 3 x 2: seed set 0 succeeds on episodes 0 and 2, seed set 1 on episode 1 only.
    outcomes = [episode(s, i, ok) for s, row in enumerate([(1, 0, 1), (0, 1, 0)]) for i, ok in enumerate(row)]
    protocol = {"tasks": ["open_drawer"], "episodes": 3, "seeds": 2, "sampling_steps": 3,
                "foundation": {"detector": "manual"}}
    report = {"protocol": protocol, "models": {"gravmad": {"checkpoint": "m", "episodes": outcomes}}}
    small = restrict_report(report, episodes=2, seeds=2)
    task = small["models"]["gravmad"]["tasks"]["open_drawer"]
    assert small["protocol"]["episodes"] == 2 and task["success_per_seed"] == [0.5, 0.5]
    assert task["reasons"] == {"step limit": 2, "success": 2} and len(small["models"]["gravmad"]["episodes"]) == 4
    first_set = restrict_report(report, episodes=3, seeds=1)["models"]["gravmad"]
    assert first_set["average_success"] == pytest.approx(2 / 3) and first_set["checkpoint"] == "m"
    with pytest.raises(ValueError, match="cannot restrict a report of 3 episodes x 2 seed sets to 4 x 1"):
        restrict_report(report, episodes=4, seeds=1)


def test_each_systems_times_stand_beside_the_papers():
    from sim_bridge.evaluation import timing_table

    def episodes(keypose_ms: list[float], seconds: float) -> list[dict]:
        return [{"keypose_ms": keypose_ms, "context_ms": 40.0, "episode_s": seconds, "steps": len(keypose_ms)}] * 2

    report = {"models": {"gravmad": {"episodes": episodes([30.0, 50.0, 70.0], 2.0)},
                         "VoxPoser (Manual)": {"episodes": episodes([], 9.0)}, "mine": {"episodes": episodes([5.0], 1.0)}}}
    rows = timing_table(report).splitlines()[2:]
    assert rows == ["| gravmad | 50.0 | 40.0 | 2.0 | 3.0 | 1.81 | 97.04 |",
                    "| VoxPoser (Manual) | - | 40.0 | 9.0 | 0.0 | - | 448.01 |",
                    "| mine | 5.0 | 40.0 | 1.0 | 1.0 | - | - |"]


def test_the_systems_success_stands_beside_the_papers():
    from sim_bridge.evaluation import paper_table

    report = {"models": {"GravMAD (Manual)": {"groups": {"base": {"success": 0.9}, "novel": {"success": 0.85}}},
                         "VoxPoser": {"groups": {"base": {"success": 0.1}}},
                         "mine": {"groups": {"base": {"success": 0.5}}}}}
    rows = paper_table(report).splitlines()[4:]
    assert rows == ["| GravMAD (Manual) | 90.0 | 69.17 | 85.0 | - |", "| VoxPoser | 10.0 | 15.11 | - | 34.29 |"]
    assert paper_table({"models": {"mine": report["models"]["mine"]}}) == ""


def test_a_reports_context_is_said_once_or_per_system():
    from sim_bridge.evaluation import foundation_summary

    manual, som = {"detector": "manual", "planner": "offline"}, {"detector": "som", "planner": "offline"}
    assert foundation_summary({"protocol": {"foundation": manual}, "models": {"a": {}, "b": {}}}) == \
        "detector manual, planner offline"
    assert foundation_summary({"protocol": {}, "models": {"a": {"foundation": manual}, "b": {"foundation": som}}}) == \
        "per system: a detector manual, planner offline; b detector som, planner offline"
