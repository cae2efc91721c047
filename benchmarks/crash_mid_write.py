"""SIGKILL at seeded random moments during demo recording and training: every file left is
checked, then the next run must resume or start clean and say which.

    nice -n 10 env OMP_NUM_THREADS=1 .venv/bin/python benchmarks/crash_mid_write.py --kills 20 --seed 0

Recording: `gravmad-sim collect --task push_buttons --episodes 24 --image-size 64 --workers 2`;
training: `gravmad train` on a tiny config (the one of tests/model/test_training.py: 40 steps,
batch 2, 128 points, a checkpoint every 2 steps) over that recording. Each phase goes in rounds
in a fresh folder: a first run killed at a random moment, the next run (`--resume`) killed at
another, a third run to the end; a run that ends before its moment is the round's last. Only
the main process is killed (its workers are left to notice); each run is its own process group,
so what is left of it is found and killed, and nothing else is touched.

After each kill: every file is checked (episodes open and every member reads with
EpisodeReader, their bytes against the uninterrupted recording's; checkpoints load with
load_checkpoint, whose sha256 is checked, optimizer.pt loads and counts the checkpoint's step;
log.csv rows are whole and count 1, 2, ...; TensorBoard events read; dataset.json and
.request.json parse); temporaries are listed. A run without --resume must then refuse a folder
that holds episodes or a checkpoint, and the next run must say "resuming" or "starting clean",
remove the temporaries, and the round's last run must end with what the uninterrupted run wrote
(the episodes' bytes; the log's losses and the weights). Writes
benchmarks/results/crash_mid_write.{json,md}.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from tqdm import tqdm

from gravmad_core.data.episodes import IMAGE_KEYS, LOW_DIM_KEYS, EpisodeReader, episode_paths
from gravmad_core.fileio import atomic_write_bytes
from gravmad_core.model.checkpoint import load_checkpoint
from machine import cpu_model

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
BIN = Path(sys.executable).parent
TINY_POLICY = {"token_dim": 60, "num_heads": 2, "fps_tokens": 8, "num_layers": 1, "contrastive_negatives": 2}
# The line with which each run says what it does (collect.py, training.py).
SAYS = re.compile(r"^(resuming .*|starting clean in .*|nothing to record: .*)$", re.M)
TEMP = re.compile(r"^\..*\.tmp$")


def sha256(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def group_members(pgid: int) -> list[int]:
    """Processes of the process group `pgid` (one of our runs: each starts its own session)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid:  # fields after the name: state, ppid, pgrp, ...
            found.append(int(stat.parent.name))
    return found


def run(cmd: list[str], kill_at: float | None, log: Path, timeout: float = 600.0) -> dict[str, Any]:
    """Run `cmd` in its own session; SIGKILL its main process `kill_at` s after the start (None: let
    it end). Then wait up to 10 s for the rest of its group to exit, and kill what remains."""
    t0 = time.monotonic()
    with open(log, "w") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, start_new_session=True, cwd=ROOT)
        try:
            proc.wait(timeout=timeout if kill_at is None else kill_at)
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
    killed = kill_at is not None and proc.returncode == -signal.SIGKILL  # not one that ended just before
    wall = time.monotonic() - t0
    deadline = time.monotonic() + 10.0
    while group_members(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    orphans = group_members(proc.pid)
    if orphans:
        os.killpg(proc.pid, signal.SIGKILL)  # our own run's group only
    text = log.read_text(errors="replace")
    said = SAYS.findall(text)
    return {"killed": killed, "exit_code": proc.returncode, "wall_s": round(wall, 2), "said": said,
            "orphans_after_10s": len(orphans), "tail": text[-600:]}


# -- what a killed run left ----------------------------------------------------------------------
def check_recording(folder: Path, reference: dict[str, str]) -> dict[str, Any]:
    """Every file of a recording folder: episodes read member by member, against the reference."""
    corrupt, differ, temps, checked, episodes = [], [], [], 0, 0
    for path in sorted(folder.rglob("*")):
        rel = str(path.relative_to(folder))
        if path.is_dir():
            if TEMP.match(path.name):
                temps.append(rel + "/")
            continue
        checked += 1
        if TEMP.match(path.name):
            temps.append(rel)
            if not path.name.endswith(".npz"):
                continue  # a temporary: never read as data
        try:
            if path.name.endswith(".npz"):
                with EpisodeReader(path) as r:
                    for key in LOW_DIM_KEYS:
                        r.low_dim(key)
                    for camera in r.meta["cameras"]:
                        for key in IMAGE_KEYS:
                            r.image(camera, key)
                if not TEMP.match(path.name):
                    episodes += 1
                    if reference.get(path.name) != sha256(path):
                        differ.append(rel)
            elif rel in ("dataset.json", ".request.json"):
                json.loads(path.read_text())
            elif rel != ".writer.lock":
                corrupt.append(f"{rel} (unexpected)")
        except Exception as e:  # noqa: BLE001 - any failure to read is what this counts
            corrupt.append(f"{rel}: {e}")
    complete = (folder / "dataset.json").exists()
    return {"files": checked, "corrupt": corrupt, "differ_from_uninterrupted": differ, "temporaries": temps,
            "state": f"{episodes} episodes" + (", dataset.json" if complete else ""),
            "holds_work": episodes > 0 or complete}


def _check_checkpoint(folder: Path) -> int:
    """Load a checkpoint as the project does; its optimizer must be of the same save. Its step."""
    _, meta = load_checkpoint(folder)
    optimizer = torch.load(folder / "optimizer.pt", weights_only=True)
    counts = {int(s["step"]) for s in optimizer["state"].values()}
    if counts != {int(meta["step"])}:
        raise ValueError(f"optimizer.pt counts steps {sorted(counts)}, config.json says {meta['step']}")
    return int(meta["step"])


def _check_log(path: Path) -> int:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return 0  # opened, nothing logged yet
    header, body = rows[0], rows[1:]
    for i, row in enumerate(body, 1):
        if len(row) != len(header) or int(row[0]) != i or not all(v == "" or np.isfinite(float(v)) for v in row):
            raise ValueError(f"row {i} is cut short or out of order: {row}")
    return len(body)


def _check_events(folder: Path) -> None:
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader

    for path in folder.iterdir():
        for _ in EventFileLoader(str(path)).Load():
            pass


def check_training(run_dir: Path) -> dict[str, Any]:
    corrupt, temps, checked, state = [], [], 0, []
    for path in sorted(run_dir.iterdir()) if run_dir.exists() else []:  # killed before it made the folder
        rel = path.name
        files = [p for p in path.rglob("*") if p.is_file()] if path.is_dir() else [path]
        checked += len(files)
        # The previous checkpoint beside the new one is what the save was removing, never read.
        if TEMP.match(rel) or rel == ".checkpoint.old" and (run_dir / "checkpoint").exists():
            temps.append(rel + ("/" if path.is_dir() else ""))
            continue
        try:
            if rel in ("checkpoint", ".checkpoint.old"):
                state.append(f"{rel} step {_check_checkpoint(path)}")
            elif rel == "log.csv":
                state.append(f"log {_check_log(path)} rows")
            elif rel == "tensorboard":
                _check_events(path)
            else:
                corrupt.append(f"{rel} (unexpected)")
        except Exception as e:  # noqa: BLE001 - any failure to read is what this counts
            corrupt.append(f"{rel}: {e}")
    return {"files": checked, "corrupt": corrupt, "temporaries": temps, "state": ", ".join(state) or "empty",
            "holds_work": any(s.startswith(("checkpoint", ".checkpoint.old")) for s in state)}


def leftovers(folder: Path) -> list[str]:
    """Temporaries a finished run must not leave."""
    return sorted(p.name for p in folder.iterdir() if TEMP.match(p.name) or p.name == ".checkpoint.old")


# -- the two phases ------------------------------------------------------------------------------------
def phase(name: str, command: Callable[[Path, bool], list[str]], check: Callable[[Path], dict],
          finished: Callable[[Path], dict], kills: int, t_ref: float, rng: np.random.Generator, work: Path,
          bar: tqdm) -> tuple[list[dict], list[dict]]:
    """Rounds of kill, check, refusal probe and next run until `kills` kills; the kill rows and
    each round's last run."""
    rows, rounds = [], []
    while len(rows) < kills:
        folder = work / f"{name}_{len(rounds):02d}"
        shutil.rmtree(folder, ignore_errors=True)
        last_kill: dict | None = None
        for attempt in range(3):
            kill_at = round(float(rng.uniform(0.0, t_ref)), 2) if attempt < 2 and len(rows) < kills else None
            result = run(command(folder, attempt > 0), kill_at, work / f"{folder.name}_{attempt}.log")
            if last_kill is not None:  # this run is the one after that kill
                last_kill["next_run_said"] = result["said"][0] if len(result["said"]) == 1 else result["said"]
                last_kill["next_run"] = "killed too" if result["killed"] else f"exit {result['exit_code']}"
            if not result["killed"]:
                rounds.append({"folder": folder.name, "runs": attempt + 1, "exit_code": result["exit_code"],
                               "said": result["said"], "leftovers": leftovers(folder), **finished(folder),
                               "tail": "" if result["exit_code"] == 0 else result["tail"]})
                break
            found = check(folder)
            probe = None
            if found["holds_work"]:  # a run without --resume must not add to it or overwrite it
                probe_run = run(command(folder, False), None, work / f"{folder.name}_{attempt}_probe.log")
                errors = [ln for ln in probe_run["tail"].splitlines() if ": error: " in ln]
                probe = f"exit {probe_run['exit_code']}: {errors[-1] if errors else probe_run['tail'][-200:]}"
            last_kill = {"phase": name, "kill": len(rows) + 1, "folder": folder.name, "run": attempt + 1,
                         "kill_at_s": kill_at, "left": found["state"], "files_checked": found["files"],
                         "corrupt": found["corrupt"], "temporaries": found["temporaries"],
                         "differ_from_uninterrupted": found.get("differ_from_uninterrupted", []),
                         "orphans_after_10s": result["orphans_after_10s"], "without_resume": probe}
            rows.append(last_kill)
            bar.update()
    return rows, rounds


def said_kind(row: dict) -> str:
    said = row["next_run_said"]
    if said == [] and row["next_run"] == "killed too":
        return "killed before it said"  # the next kill's row has what the run after it said
    if not isinstance(said, str):
        return "said nothing clear"
    for prefix, kind in (("resuming", "resumed"), ("starting clean", "started clean"), ("nothing to record", "done")):
        if said.startswith(prefix):
            return kind
    return "said nothing clear"


def summary(rows: list[dict], rounds: list[dict]) -> dict[str, Any]:
    kinds = [said_kind(r) for r in rows]
    probed = [r["without_resume"] for r in rows if r["without_resume"]]
    return {"kills": len(rows), "files_checked": sum(r["files_checked"] for r in rows),
            "corrupt_files": sum(len(r["corrupt"]) for r in rows),
            "differ_from_uninterrupted": sum(len(r["differ_from_uninterrupted"]) for r in rows),
            "temporaries_found": sum(len(r["temporaries"]) for r in rows),
            "without_resume_refused": f"{sum(p.startswith('exit 2') for p in probed)} of {len(probed)}",
            "resumed": kinds.count("resumed"), "started_clean": kinds.count("started clean"),
            "nothing_left": kinds.count("done"), "killed_before_saying": kinds.count("killed before it said"),
            "unclear": kinds.count("said nothing clear"),
            "orphans": sum(r["orphans_after_10s"] for r in rows), "rounds": len(rounds),
            "rounds_equal": sum(r["equal_to_uninterrupted"] and r["exit_code"] == 0 for r in rounds),
            "leftovers_after_finish": sum(len(r["leftovers"]) for r in rounds)}


def with_summary(report: dict) -> dict:
    """The report with its summary (re)computed from its kill rows and rounds."""
    parts = {name: summary([r for r in report["kills"] if r["phase"] == name], report["rounds"][name])
             for name in ("recording", "training")}
    report["summary"] = {"kills": sum(p["kills"] for p in parts.values()),
                         "corrupt_files": sum(p["corrupt_files"] for p in parts.values()), **parts}
    return report


def write(report: dict, name: str) -> int:
    """Write the results; exit code 1 when a check failed."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    text = json.dumps(report, indent=1).replace(report["work"], "WORK")
    atomic_write_bytes(RESULTS / f"{name}.json", text.encode())
    atomic_write_bytes(RESULTS / f"{name}.md", markdown(report).encode())
    print(markdown(report).split("\n\nPer kill")[0])
    s = report["summary"]
    bad = s["corrupt_files"] + sum(s[p]["unclear"] + s[p]["rounds"] - s[p]["rounds_equal"]
                                   for p in ("recording", "training"))
    return 1 if bad else 0


def markdown(report: dict) -> str:
    s, m = report["summary"], report["machine"]
    lines = [f"# Crashes mid-write: {s['kills']} SIGKILLs, {s['corrupt_files']} corrupt files", "",
             f"`{report['command']}`", "",
             f"Machine: {m['nproc']} CPUs ({m['cpu']}), Python {m['python']}, load average {m['load_before']} "
             f"before and {m['load_after']} after (other jobs shared the cores). Commit {report['commit']}; "
             f"{report['wall_min']} min.", "",
             f"Recording: `{report['recording_command']}`, uninterrupted {report['recording_reference_s']} s. "
             f"Training: `{report['training_command']}` ({report['training_config']}), uninterrupted "
             f"{report['training_reference_s']} s. Kill moments: uniform in (0, the uninterrupted run's wall time), "
             f"seed {report['seed']}; SIGKILL to the main process.", "",
             "| | recording | training |", "|---|---|---|"]
    for key, label in (("kills", "kills"), ("files_checked", "files checked after the kills"),
                       ("corrupt_files", "corrupt or half-written files"),
                       ("differ_from_uninterrupted", "episodes whose bytes differ from the uninterrupted run's"),
                       ("temporaries_found", "temporaries found after a kill"),
                       ("without_resume_refused", "runs without --resume that refused the folder (of those probed)"),
                       ("resumed", "next run said: resuming"), ("started_clean", "next run said: starting clean"),
                       ("nothing_left", "next run said: nothing to record (the killed run had finished)"),
                       ("killed_before_saying", "next run killed (the next kill) before it said"),
                       ("unclear", "next run said nothing clear"), ("orphans", "processes left 10 s after a kill"),
                       ("rounds", "rounds (folders) finished"),
                       ("rounds_equal", "finished rounds equal to the uninterrupted run"),
                       ("leftovers_after_finish", "temporaries left after a finished round")):
        lines.append(f"| {label} | {s['recording'][key]} | {s['training'][key]} |")
    lines += ["", "Per kill: the moment, what the killed run left (checked file by file), the temporaries it left, "
              "what a run without --resume did, and what the next run said.", "",
              "| phase | kill | folder / run | at s | left | files | corrupt | temporaries | without --resume | "
              "next run said |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in report["kills"]:
        lines.append(f"| {r['phase']} | {r['kill']} | {r['folder']} / {r['run']} | {r['kill_at_s']} | {r['left']} | "
                     f"{r['files_checked']} | {len(r['corrupt'])} | {', '.join(r['temporaries']) or '-'} | "
                     f"{r['without_resume'] or '- (nothing to refuse)'} | {r['next_run_said']} |")
    return "\n".join(lines).replace(str(report["work"]), "WORK") + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kills", type=int, default=20, help="SIGKILLs per phase")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=24)
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--work", type=Path, default=Path("/tmp/crash_mid_write"))
    parser.add_argument("--name", default="crash_mid_write", help="results file name (without .md/.json)")
    parser.add_argument("--rebuild", action="store_true",
                        help="recompute the summary and the .md from the rows of the saved .json (no runs)")
    args = parser.parse_args(argv)
    if args.rebuild:
        report = json.loads((RESULTS / f"{args.name}.json").read_text())
        return write(with_summary(report), args.name)
    started = time.monotonic()
    load_before = os.getloadavg()[0]
    work = args.work.resolve()
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    rng = np.random.default_rng(args.seed)

    collect_args = ["collect", "--task", "push_buttons", "--episodes", str(args.episodes), "--image-size", "64",
                    "--workers", "2"]

    def collect_cmd(folder: Path, resume: bool) -> list[str]:
        return [str(BIN / "gravmad-sim"), *collect_args, "--out", str(folder), *(["--resume"] if resume else [])]

    reference_rec = work / "recording_uninterrupted"
    ref = run(collect_cmd(reference_rec, False), None, work / "recording_uninterrupted.log")
    assert ref["exit_code"] == 0, ref["tail"]
    rec_ref = {p.name: sha256(p) for p in episode_paths(reference_rec)}
    manifest_ref = (reference_rec / "dataset.json").read_text()

    def recording_finished(folder: Path) -> dict[str, Any]:
        same = ({p.name: sha256(p) for p in episode_paths(folder)} == rec_ref
                and (folder / "dataset.json").read_text() == manifest_ref)
        return {"equal_to_uninterrupted": same}

    train_cfg = {"data": [str(reference_rec)], "policy": TINY_POLICY, "num_points": 128, "batch_size": 2,
                 "steps": args.steps, "val_episodes": 1, "val_every": 10, "checkpoint_every": 2, "sampling_steps": 2,
                 "warmup_steps": 1}

    def train_cmd(folder: Path, resume: bool) -> list[str]:
        config = work / f"{folder.name}.yaml"
        config.write_text(yaml.safe_dump({**train_cfg, "out": str(folder)}))
        return [str(BIN / "gravmad"), "train", "--config", str(config), *(["--resume"] if resume else [])]

    reference_run = work / "training_uninterrupted"
    ref_train = run(train_cmd(reference_run, False), None, work / "training_uninterrupted.log")
    assert ref_train["exit_code"] == 0, ref_train["tail"]

    def losses(folder: Path) -> list[str]:
        with open(folder / "log.csv", newline="") as f:
            return [r["loss"] for r in csv.DictReader(f)]

    weights_ref = sha256(reference_run / "checkpoint" / "model.safetensors")
    losses_ref = losses(reference_run)

    def training_finished(folder: Path) -> dict[str, Any]:
        try:
            _check_checkpoint(folder / "checkpoint")
            same_losses = losses(folder) == losses_ref
            same_weights = sha256(folder / "checkpoint" / "model.safetensors") == weights_ref
        except Exception as e:  # noqa: BLE001 - reported
            return {"equal_to_uninterrupted": False, "error": str(e)}
        return {"equal_to_uninterrupted": same_losses and same_weights, "same_losses": same_losses,
                "same_weights": same_weights}

    bar = tqdm(total=2 * args.kills, desc="kills", unit="kill", dynamic_ncols=True)
    rec_rows, rec_rounds = phase("recording", collect_cmd, lambda f: check_recording(f, rec_ref), recording_finished,
                                 args.kills, ref["wall_s"], rng, work, bar)
    train_rows, train_rounds = phase("training", train_cmd, check_training, training_finished, args.kills,
                                     ref_train["wall_s"], rng, work, bar)
    bar.close()

    report = {
        "command": " ".join(["python", "benchmarks/crash_mid_write.py", *(argv if argv is not None else sys.argv[1:])]),
        "commit": subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                 cwd=ROOT).stdout.strip(),
        "machine": {"nproc": os.cpu_count(), "cpu": cpu_model(), "python": platform.python_version(),
                    "load_before": round(load_before, 2), "load_after": round(os.getloadavg()[0], 2)},
        "seed": args.seed, "work": str(work),
        "recording_command": "gravmad-sim " + " ".join(collect_args) + " --out DIR [--resume]",
        "recording_reference_s": ref["wall_s"],
        "training_command": "gravmad train --config FILE [--resume]",
        "training_config": ", ".join(f"{k} {v}" for k, v in train_cfg.items() if k not in ("data", "policy")) +
                           ", the tiny policy of tests/model/test_training.py, on the uninterrupted recording",
        "training_reference_s": ref_train["wall_s"],
        "kills": rec_rows + train_rows, "rounds": {"recording": rec_rounds, "training": train_rounds},
        "wall_min": round((time.monotonic() - started) / 60, 1),
    }
    return write(with_summary(report), args.name)


if __name__ == "__main__":
    sys.exit(main())
