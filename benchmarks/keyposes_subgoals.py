"""Keyposes and sub-goal keyposes per demo for each task, and whether the sub-goals land
where a person expects them; the keypose timeline of one demo per task for the docs.

    .venv/bin/python benchmarks/keyposes_subgoals.py --demos 20

Records the demos in-process (the touch signal and keyposes need no images), spreading them
over each task's variations. Writes benchmarks/results/keyposes_subgoals.{json,md} and
docs/keyposes/<task>.png.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

from gravmad_core.data.episodes import write_episode
from gravmad_core.fileio import atomic_write_bytes
from gravmad_core.keyposes import segment_episode
from gravmad_core.viz.keyposes import plot_keypose_timeline
from sim_bridge.expert import ExpertRunner
from sim_bridge.recording import record_episode
from sim_bridge.tasks import TASKS
from sim_bridge.world.world import World

ROOT = Path(__file__).resolve().parent.parent
RESULTS, DOCS = ROOT / "benchmarks" / "results", ROOT / "docs" / "keyposes"
PAPER_AVG_KEYPOSES = {  # the paper's task table, "Avg. Keyposes"
    "open_drawer": 3.0, "slide_block_to_color_target": 4.7, "push_buttons": 3.8, "meat_off_grill": 5.0,
    "close_drawer": 2.0, "open_drawer_small": 3.0, "push_button_light": 2.0, "meat_on_grill": 5.0,
}
CONTACT_N = 0.1  # N: fingers touching something at a keypose (a slide_block push is ~0.45 N)


def expectation(task: str, low: dict[str, np.ndarray], keyposes: list[int], subgoals: list[int]) -> dict[str, bool]:
    """What a person expects of the sub-goals of one demo, as named checks."""
    contact = [k for k in keyposes if low["touch_force"][k].sum() > CONTACT_N]
    g = low["gripper_open"]
    if task in ("push_buttons", "push_button_light"):
        return {"one sub-goal per press, nothing else": subgoals == contact and len(contact) >= 1}
    if task in ("meat_off_grill", "meat_on_grill", "open_drawer", "open_drawer_small"):
        changes = [k for k in keyposes if g[k] != g[k - 1]]
        grasp_release = len(changes) == 2 and g[changes[0]] == 0 and g[changes[1]] == 1
        return {
            "grasp and release are sub-goals": grasp_release and changes[0] in subgoals and changes[1] == subgoals[-1],
            "no other sub-goal": set(subgoals) == set(changes),
            "others only beside a gripper change (<= 2 frames)": all(min(abs(k - c) for c in changes) <= 2
                                                                     for k in subgoals),
        }
    if task == "slide_block_to_color_target":
        push_end = keyposes[-2] if len(keyposes) >= 2 else None
        return {
            "push end in contact": push_end in contact,
            "push end is a sub-goal": push_end in subgoals,
            "lift after the push is a sub-goal": subgoals[-1] == keyposes[-1],
            "no approach keypose is a sub-goal": not set(keyposes[:-2]) & set(subgoals),
        }
    if task == "close_drawer":
        return {
            "push end (last keypose, in contact) is a sub-goal": keyposes[-1] in contact and subgoals[-1] == keyposes[-1],
            "no approach keypose is a sub-goal": not set(k for k in keyposes if k not in contact) & set(subgoals),
        }
    return {}


def variations(task: str, n: int) -> list[tuple[int, int]]:
    """n (variation, seed) pairs spread over the task's variations."""
    count = TASKS[task].variation_count
    picks = np.linspace(0, count - 1, min(n, count)).round().astype(int).tolist()
    return [(picks[k % len(picks)], k // len(picks)) for k in range(n)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--demos", type=int, default=20)
    parser.add_argument("--tasks", nargs="*", default=list(PAPER_AVG_KEYPOSES))
    args = parser.parse_args()
    world, runner = World(("front",), 32), ExpertRunner()
    DOCS.mkdir(parents=True, exist_ok=True)
    rows, start = {}, time.perf_counter()
    for task in args.tasks:
        counts, checks, gaps, releases, failed = [], Counter(), Counter(), Counter(), 0
        for n, (variation, seed) in enumerate(variations(task, args.demos)):
            episode, why = record_episode(world, runner, task, variation, seed)
            if episode is None:
                failed += 1
                continue
            low = episode.low_dim
            seg = segment_episode(low["gripper_open"], low["joint_velocities"], low["touch_force"], episode.meta["kind"])
            counts.append((len(seg.keyposes), len(seg.subgoals)))
            for name, ok in expectation(task, low, seg.keyposes, seg.subgoals).items():
                checks[name] += int(ok)
            touching = low["touch_force"].sum(axis=1) > CONTACT_N
            for counter, edges in ((gaps, touching[1:] & ~touching[:-1]), (releases, ~touching[1:] & touching[:-1])):
                for edge in np.flatnonzero(edges) + 1:  # contact onset / release -> the next keypose
                    later = [k for k in seg.keyposes if k >= edge]
                    if later:
                        counter[int(later[0] - edge)] += 1
            if n == 0:
                with tempfile.TemporaryDirectory() as tmp:
                    path = Path(tmp) / "episode_00000.npz"
                    write_episode(path, episode)
                    plot_keypose_timeline(path, DOCS / f"{task}.png")
        k, s = np.array(counts).T
        rows[task] = {
            "demos": len(counts), "failed_demos": failed, "kind": TASKS[task].kind.value,
            "keyposes": {"mean": float(k.mean()), "min": int(k.min()), "max": int(k.max())},
            "subgoals": {"mean": float(s.mean()), "min": int(s.min()), "max": int(s.max())},
            "paper_avg_keyposes": PAPER_AVG_KEYPOSES.get(task),
            "checks": {name: f"{v}/{len(counts)}" for name, v in checks.items()},
            "contact_onset_to_next_keypose_frames": dict(sorted(gaps.items())),
            "contact_release_to_next_keypose_frames": dict(sorted(releases.items())),
        }
        print(task, rows[task]["keyposes"], rows[task]["subgoals"], rows[task]["checks"])
    world.close()
    runner.close()
    command = f"benchmarks/keyposes_subgoals.py --demos {args.demos} --tasks {' '.join(args.tasks)}"
    machine = f"{platform.machine()}, shared 2-core development machine (other processes were running)"
    result = {"command": command, "machine": machine, "wall_s": round(time.perf_counter() - start, 1), "tasks": rows}
    atomic_write_bytes(RESULTS / "keyposes_subgoals.json", json.dumps(result, indent=1).encode())
    lines = [
        "# Keyposes and sub-goal keyposes per demo", "",
        f"`{command}` on {machine}, {result['wall_s']} s. Demos spread over each task's variations; "
        "keyposes as PerAct / 3D Diffuser Actor, sub-goals by Algorithms 2-4 with the paper's thresholds on the "
        "touch signal of `gravmad_core/keyposes/subgoals.py`.", "",
        "| task | kind | demos | keyposes mean (min-max) | paper Avg. Keyposes | sub-goals mean (min-max) |",
        "|---|---|---|---|---|---|",
    ]
    for task, r in rows.items():
        kp, sg = r["keyposes"], r["subgoals"]
        lines.append(f"| {task} | {r['kind']} | {r['demos']} | {kp['mean']:.2f} ({kp['min']}-{kp['max']}) | "
                     f"{r['paper_avg_keyposes']} | {sg['mean']:.2f} ({sg['min']}-{sg['max']}) |")
    lines += ["", "## Where the sub-goals land", "", "| task | check | demos passing |", "|---|---|---|"]
    for task, r in rows.items():
        for name, v in r["checks"].items():
            lines.append(f"| {task} | {name} | {v} |")
    lines += ["", "## Frames from a contact change to the next keypose", "",
              "The touch signal's 6-frame average makes a contact change count for a keypose up to 6 frames after it.",
              "", "| task | onset: frames to the next keypose (count) | release: frames to the next keypose (count) |",
              "|---|---|---|"]
    for task, r in rows.items():
        text = [", ".join(f"{g} ({c})" for g, c in r[key].items()) or "-"
                for key in ("contact_onset_to_next_keypose_frames", "contact_release_to_next_keypose_frames")]
        lines.append(f"| {task} | {text[0]} | {text[1]} |")
    lines += ["", "Timelines of the first demo of each task: `docs/keyposes/<task>.png`."]
    atomic_write_bytes(RESULTS / "keyposes_subgoals.md", ("\n".join(lines) + "\n").encode())
    print(f"wrote {RESULTS / 'keyposes_subgoals.md'}")


if __name__ == "__main__":
    main()
