"""gravmad-sim from the shell: recording works, bad input gets one clear line and writes nothing."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from gravmad_core.data.episodes import EpisodeReader, episode_paths, exclusive_folder

CLI = [sys.executable, "-m", "sim_bridge.cli"]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=300)


def error_lines(proc: subprocess.CompletedProcess) -> list[str]:
    return [line for line in proc.stderr.splitlines() if line.startswith("gravmad-sim: error")]


def test_collect_with_two_workers(tmp_path):
    out = tmp_path / "rec"
    proc = run("collect", "--task", "slide_block_to_color_target", "--episodes", "4", "--out", str(out),
               "--workers", "2", "--image-size", "64")
    assert proc.returncode == 0, proc.stderr
    paths = episode_paths(out)
    assert [p.name for p in paths] == [f"episode_{i:05d}.npz" for i in range(4)]
    # Variations in turn, seeds counting up, the same assignment as one worker would make.
    metas = [EpisodeReader(p).meta for p in paths]
    assert [(m["variation"], m["seed"]) for m in metas] == [(0, 0), (1, 0), (2, 0), (3, 0)]
    manifest = json.loads((out / "dataset.json").read_text())
    assert manifest["episodes"] == 4 and manifest["format_version"] == 1
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == [".request.json", ".writer.lock"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--task", "no_such_task"], "unknown task 'no_such_task'"),
        (["--task", "open_drawer", "--variations", "3"], "variation(s) [3] out of range 0..2"),
        (["--task", "open_drawer", "--episodes", "0"], "--episodes must be at least 1"),
    ],
)
def test_bad_requests_write_nothing(tmp_path, args, message):
    out = tmp_path / "rec"
    proc = run("collect", "--episodes", "1", "--out", str(out), *args)
    assert proc.returncode == 2
    assert error_lines(proc) and message in error_lines(proc)[0] and len(error_lines(proc)) == 1
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_unwritable_output_folder(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    for out in (blocker / "rec", "/proc/gravmad_rec"):
        proc = run("collect", "--task", "push_buttons", "--episodes", "1", "--out", str(out))
        assert proc.returncode == 2 and "cannot create" in error_lines(proc)[0], proc.stderr
        assert "Traceback" not in proc.stderr


def test_second_writer_is_refused(tmp_path):
    out = tmp_path / "rec"
    out.mkdir()
    with exclusive_folder(out):
        proc = run("collect", "--task", "push_buttons", "--episodes", "1", "--out", str(out))
    assert proc.returncode == 2
    assert "being written by another process" in error_lines(proc)[0]
    assert sorted(os.listdir(out)) == [".writer.lock"]


def test_folder_with_episodes_is_not_overwritten(tmp_path):
    out = tmp_path / "rec"
    assert run("collect", "--task", "push_buttons", "--episodes", "1", "--out", str(out),
               "--image-size", "64").returncode == 0
    before = (out / "episode_00000.npz").read_bytes()
    proc = run("collect", "--task", "push_buttons", "--episodes", "1", "--out", str(out))
    assert proc.returncode == 2 and "already holds episodes" in error_lines(proc)[0]
    assert (out / "episode_00000.npz").read_bytes() == before


def test_a_killed_recording_is_refused_then_resumed_to_the_bytes_of_an_uninterrupted_one(tmp_path):
    args = ["collect", "--task", "push_buttons", "--episodes", "5", "--image-size", "64"]
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    assert run(*args, "--out", str(whole)).returncode == 0
    proc = subprocess.Popen([*CLI, *args, "--out", str(killed)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline and not (killed / "episode_00001.npz").exists():
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL, "the recording ended before it could be killed"
    kept = len(episode_paths(killed))
    assert 2 <= kept < 5 and not (killed / "dataset.json").exists()
    (killed / ".dataset.json.k1ll3d.tmp").write_text('{"format_')  # as a kill inside the manifest's write leaves
    proc = run(*args, "--out", str(killed))
    assert proc.returncode == 2 and "already holds episodes of an interrupted recording" in error_lines(proc)[0]
    proc = run(*args, "--out", str(killed), "--resume")
    assert proc.returncode == 0, proc.stderr
    assert f"resuming {killed}: {kept} of 5 demos already recorded" in proc.stdout
    assert "removed the temporary files ['.dataset.json.k1ll3d.tmp']" in proc.stdout
    assert [p.read_bytes() for p in episode_paths(killed)] == [p.read_bytes() for p in episode_paths(whole)]
    assert (killed / "dataset.json").read_text() == (whole / "dataset.json").read_text()
    assert sorted(os.listdir(killed)) == sorted(os.listdir(whole))  # no temporaries
    proc = run(*args, "--out", str(killed), "--resume")
    assert proc.returncode == 0 and f"nothing to record: {killed} already holds the complete recording" in proc.stdout
    proc = run(*args, "--episodes", "6", "--out", str(killed), "--resume")
    assert proc.returncode == 2 and "another request (differs in ['episodes'])" in error_lines(proc)[0]


def test_list_names_every_task():
    proc = run("list")
    assert proc.returncode == 0
    assert "push_button_light" in proc.stdout and "max_steps=3" in proc.stdout


def test_bad_eval_arguments_are_one_clear_error(tmp_path):
    for args, message in ((["--checkpoint", str(tmp_path), "--tasks", "no_such_task"], "no_such_task"),
                          (["--checkpoint", str(tmp_path / "none"), "--tasks", "push_buttons"], "no checkpoint here")):
        proc = run("eval", *args)
        assert proc.returncode == 2 and len(error_lines(proc)) == 1 and message in error_lines(proc)[0], proc.stderr
        assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("lift", ["-0.01", "nan"])
def test_eval_refuses_a_bad_floor_lift_before_it_starts(lift):
    proc = run("eval", "--checkpoint", "models/gravmad_base4", "--tasks", "push_buttons", "--floor-lift-m", lift)
    assert proc.returncode == 2 and "floor_lift_m" in error_lines(proc)[0], proc.stderr
    assert "Traceback" not in proc.stderr and "eval gravmad" not in proc.stderr
