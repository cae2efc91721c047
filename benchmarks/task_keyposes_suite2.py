"""Keyposes and sub-goal keyposes per demo of the second part of the task suite (issue 7),
against the paper's "Avg. Keyposes", and whether each task's episode repeats bit for bit.

    .venv/bin/python benchmarks/task_keyposes_suite2.py --demos 10

Demos are spread over each task's variations (as benchmarks/keyposes_subgoals.py does for
the first eight tasks). The first (variation, seed) of each task is recorded a second time,
after another demo, and both recordings are compared byte for byte. Writes
benchmarks/results/task_keyposes_suite2.{json,md}.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import platform
import time
from pathlib import Path

import numpy as np

from gravmad_core.data.episodes import encode_episode
from gravmad_core.fileio import atomic_write_bytes
from gravmad_core.keyposes import segment_episode
from keyposes_subgoals import variations  # benchmarks/ is the script's folder
from sim_bridge.expert import ExpertRunner
from sim_bridge.recording import record_episode
from sim_bridge.tasks import TASKS
from sim_bridge.world.world import World

RESULTS = Path(__file__).resolve().parent / "results"
# The paper's Avg. Keyposes: base and novel task tables (Appendix B), additional novel tasks' table.
PAPER_AVG_KEYPOSES = {
    "close_jar": 6.0, "light_bulb_in": 7.0, "put_item_in_drawer": 12.0, "stack_blocks": 14.6,
    "insert_onto_square_peg": 5.0, "stack_cups": 10.0, "place_cups": 11.5, "place_wine_at_rack_location": 5.0,
    "close_jar_banana": 6.0, "close_jar_distractor": 6.0, "condition_block": 11.0, "stack_cups_blocks": 10.0,
    "push_buttons_shape": 2.0, "button_close_jar": 8.0, "pour_from_cup_to_cup": 6.0,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--demos", type=int, default=10)
    parser.add_argument("--tasks", nargs="*", default=list(PAPER_AVG_KEYPOSES))
    args = parser.parse_args()
    world, runner = World(("front",), 32), ExpertRunner()
    rows, start = {}, time.perf_counter()
    for task in args.tasks:
        counts, failures, digests = [], [], []
        picks = variations(task, args.demos)
        for n, (variation, seed) in enumerate([*picks, picks[0]]):  # the first again, after the others
            episode, why = record_episode(world, runner, task, variation, seed)
            if episode is None:
                failures.append(why)
                continue
            if n < len(picks):
                low = episode.low_dim
                seg = segment_episode(low["gripper_open"], low["joint_velocities"], low["touch_force"],
                                      episode.meta["kind"])
                counts.append((len(seg.keyposes), len(seg.subgoals)))
            if n in (0, len(picks)):
                digests.append(hashlib.sha256(encode_episode(episode)).hexdigest())
        k, s = np.array(counts).T if counts else (np.zeros(1), np.zeros(1))
        rows[task] = {
            "demos": len(counts), "failed_demos": failures, "kind": TASKS[task].kind.value,
            "keyposes": {"mean": float(k.mean()), "min": int(k.min()), "max": int(k.max())},
            "subgoals": {"mean": float(s.mean()), "min": int(s.min()), "max": int(s.max())},
            "paper_avg_keyposes": PAPER_AVG_KEYPOSES.get(task),
            "repeat": {"variation": picks[0][0], "seed": picks[0][1],
                       "identical": len(digests) == 2 and digests[0] == digests[1]},
        }
        print(task, rows[task]["keyposes"], rows[task]["subgoals"], rows[task]["repeat"], flush=True)
    world.close()
    runner.close()
    command = f"benchmarks/task_keyposes_suite2.py --demos {args.demos} --tasks {' '.join(args.tasks)}"
    machine = f"{platform.machine()}, shared 2-core development machine (other processes were running)"
    result = {"command": command, "machine": machine, "wall_s": round(time.perf_counter() - start, 1), "tasks": rows}
    atomic_write_bytes(RESULTS / "task_keyposes_suite2.json", json.dumps(result, indent=1).encode())
    lines = [
        "# Keyposes and sub-goal keyposes per demo: the second part of the task suite", "",
        f"`{command}` on {machine}, {result['wall_s']} s. Demos spread over each task's variations; keyposes as "
        "PerAct / 3D Diffuser Actor, sub-goals by `gravmad_core.keyposes.segment_episode`. \"Repeats\": the first "
        "demo recorded again after the others gives the same episode bytes.", "",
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
    atomic_write_bytes(RESULTS / "task_keyposes_suite2.md", ("\n".join(lines) + "\n").encode())
    print(f"wrote {RESULTS / 'task_keyposes_suite2.md'}")


if __name__ == "__main__":
    main()
