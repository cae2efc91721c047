"""Keyposes and sub-goal keyposes per demo for each task against the paper's "Avg. Keyposes",
whether the sub-goals land where a person expects them, whether a task's episode repeats bit
for bit, and the keypose timeline of one demo per task for the docs.

    .venv/bin/python benchmarks/keyposes_subgoals.py --demos 20 [--tasks ...]

Records the demos in-process (the touch signal and keyposes need no images), spreading them
over each task's variations. The first (variation, seed) of each task is recorded a second
time, after the others, and both recordings are compared byte for byte. Writes
benchmarks/results/keyposes_subgoals.{json,md} (a run replaces the rows of the tasks it names
and keeps the others, each with its command) and docs/keyposes/<task>.png.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import platform
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

from gravmad_core.data.episodes import encode_episode, write_episode
from gravmad_core.fileio import atomic_write_bytes
from gravmad_core.keyposes import segment_episode
from gravmad_core.viz.keyposes import plot_keypose_timeline
from sim_bridge.expert import ExpertRunner
from sim_bridge.recording import record_episode
from sim_bridge.tasks import TASKS
from sim_bridge.world.world import World

ROOT = Path(__file__).resolve().parent.parent
RESULTS, DOCS = ROOT / "benchmarks" / "results", ROOT / "docs" / "keyposes"
# The paper's "Avg. Keyposes": base and novel task tables (Appendix B), additional novel tasks' table.
PAPER_AVG_KEYPOSES = {
    "open_drawer": 3.0, "slide_block_to_color_target": 4.7, "push_buttons": 3.8, "meat_off_grill": 5.0,
    "close_jar": 6.0, "light_bulb_in": 7.0, "put_item_in_drawer": 12.0, "stack_blocks": 14.6,
    "insert_onto_square_peg": 5.0, "stack_cups": 10.0, "place_cups": 11.5, "place_wine_at_rack_location": 5.0,
    "close_drawer": 2.0, "open_drawer_small": 3.0, "push_button_light": 2.0, "meat_on_grill": 5.0,
    "close_jar_banana": 6.0, "close_jar_distractor": 6.0, "condition_block": 11.0, "stack_cups_blocks": 10.0,
    "push_buttons_shape": 2.0, "button_close_jar": 8.0, "pour_from_cup_to_cup": 6.0,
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
    # a push starts at the keypose before the first one in contact (behind the block, in front of the handle)
    first = keyposes.index(contact[0]) if contact else 0
    push_start = keyposes[first - 1] if first else None
    approach = set(keyposes[:max(first - 1, 0)])
    if task == "slide_block_to_color_target":
        push_end = keyposes[-2] if len(keyposes) >= 2 else None
        return {
            "push start is a sub-goal": push_start in subgoals,
            "push end in contact": push_end in contact,
            "push end is a sub-goal": push_end in subgoals,
            "lift after the push is a sub-goal": subgoals[-1] == keyposes[-1],
            "no approach keypose is a sub-goal": not approach & set(subgoals),
        }
    if task == "close_drawer":
        return {
            "push start is a sub-goal": push_start in subgoals,
            "push end (last keypose, in contact) is a sub-goal": keyposes[-1] in contact and subgoals[-1] == keyposes[-1],
            "no approach keypose is a sub-goal": not approach & set(subgoals),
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
    command = f"benchmarks/keyposes_subgoals.py --demos {args.demos} --tasks {' '.join(args.tasks)}"
    machine = f"{platform.machine()}, shared 2-core development machine (other processes were running)"
    world, runner = World(("front",), 32), ExpertRunner()
    DOCS.mkdir(parents=True, exist_ok=True)
    results = RESULTS / "keyposes_subgoals.json"
    rows = json.loads(results.read_text())["tasks"] if results.exists() else {}
    for task in args.tasks:
        start = time.perf_counter()
        counts, checks, gaps, releases, failures, digests = [], Counter(), Counter(), Counter(), [], []
        picks = variations(task, args.demos)
        for n, (variation, seed) in enumerate([*picks, picks[0]]):  # the first again, after the others
            episode, why = record_episode(world, runner, task, variation, seed)
            if episode is None:
                failures.append(f"v{variation} seed {seed}: {why}")
                continue
            if n in (0, len(picks)):
                digests.append(hashlib.sha256(encode_episode(episode)).hexdigest())
            if n == len(picks):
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
                    episode_path = Path(tmp) / "episode_00000.npz"
                    write_episode(episode_path, episode)
                    plot_keypose_timeline(episode_path, DOCS / f"{task}.png")
        k, s = np.array(counts).T if counts else (np.zeros(1, int), np.zeros(1, int))
        rows[task] = {
            "command": command, "machine": machine,
            "demos": len(counts), "failed_demos": failures, "kind": TASKS[task].kind.value,
            "keyposes": {"mean": float(k.mean()), "min": int(k.min()), "max": int(k.max())},
            "subgoals": {"mean": float(s.mean()), "min": int(s.min()), "max": int(s.max())},
            "paper_avg_keyposes": PAPER_AVG_KEYPOSES.get(task),
            "checks": {name: f"{v}/{len(counts)}" for name, v in checks.items()},
            "contact_onset_to_next_keypose_frames": dict(sorted(gaps.items())),
            "contact_release_to_next_keypose_frames": dict(sorted(releases.items())),
            "repeat": {"variation": picks[0][0], "seed": picks[0][1],
                       "identical": len(digests) == 2 and digests[0] == digests[1]},
        }
        print(task, rows[task]["keyposes"], rows[task]["subgoals"], rows[task]["checks"])
        rows[task]["wall_s"] = round(time.perf_counter() - start, 1)
    world.close()
    runner.close()
    rows = {t: rows[t] for t in PAPER_AVG_KEYPOSES if t in rows}  # the paper's order
    atomic_write_bytes(results, json.dumps({"tasks": rows}, indent=1).encode())
    lines = [
        "# Keyposes and sub-goal keyposes per demo", "",
        "Demos spread over each task's variations; keyposes as PerAct / 3D Diffuser Actor, sub-goals by "
        "Algorithms 2-4 with the paper's thresholds on the touch signal of `gravmad_core/keyposes/subgoals.py`. "
        "\"Repeats\": the first demo recorded again after the others gives the same episode bytes. Rows come "
        "from these runs:", "",
        *sorted({f"- `{r['command']}` on {r['machine']}" for r in rows.values()}), "",
        "| task | kind | demos | keyposes mean (min-max) | paper Avg. Keyposes | sub-goals mean (min-max) | repeats |",
        "|---|---|---|---|---|---|---|",
    ]
    for task, r in rows.items():
        kp, sg = r["keyposes"], r["subgoals"]
        lines.append(f"| {task} | {r['kind']} | {r['demos']} | {kp['mean']:.2f} ({kp['min']}-{kp['max']}) | "
                     f"{r['paper_avg_keyposes']} | {sg['mean']:.2f} ({sg['min']}-{sg['max']}) | "
                     f"{'yes' if r['repeat']['identical'] else 'NO'} |")
    failed = [(t, w) for t, r in rows.items() for w in r["failed_demos"]]
    if failed:
        lines += ["", "Failed demos:", ""] + [f"- {t}: {w}" for t, w in failed]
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
