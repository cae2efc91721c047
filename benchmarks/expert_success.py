"""Expert success per task and variation over N seeds (issue: >= 95% of 20 seeds).

    .venv/bin/python benchmarks/expert_success.py --seeds 20 --workers 2
    .venv/bin/python benchmarks/expert_success.py --seeds 2 --seed-start 2 --workers 1 --tasks ...

Updates the rows of the tasks it ran in benchmarks/results/expert_success.{json,md}: a run
from seed 0 replaces a task's row; a run from --seed-start S adds its seeds to a row that
holds seeds 0..S-1 (each run's command is kept with the row).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import platform
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from gravmad_core.fileio import atomic_write_bytes
from sim_bridge.expert import ExpertFailed, ExpertRunner
from sim_bridge.tasks import TASKS, make_task
from sim_bridge.world.world import World

RESULTS = Path(__file__).parent / "results"
_rig: tuple[World, ExpertRunner] | None = None


def _init() -> None:
    global _rig
    _rig = (World(("front",), 64), ExpertRunner())


def _attempt(job: tuple[str, int, int]) -> tuple[str, int, int, bool, str]:
    name, variation, seed = job
    world, runner = _rig
    task = make_task(name, world, variation, seed)
    try:
        runner.run(task)
    except ExpertFailed as e:
        return name, variation, seed, False, str(e)
    ok = task.success()
    return name, variation, seed, ok, "" if ok else "finished but not done"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--seed-start", type=int, default=0,
                        help="first seed; > 0 adds seeds to rows that hold seeds 0..start-1")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--tasks", nargs="*", default=sorted(TASKS))
    args = parser.parse_args()
    jobs = [(n, v, s) for n in args.tasks for v in range(TASKS[n].variation_count)
            for s in range(args.seed_start, args.seed_start + args.seeds)]
    start = time.perf_counter()
    with mp.get_context("forkserver").Pool(args.workers, _init) as pool:
        results = list(tqdm(pool.imap(_attempt, jobs, chunksize=4), total=len(jobs), desc="expert demos"))
    elapsed = time.perf_counter() - start
    machine = f"{platform.processor() or platform.machine()}, {mp.cpu_count()} cores"
    command = (f"benchmarks/expert_success.py --seeds {args.seeds}"
               + (f" --seed-start {args.seed_start}" if args.seed_start else "")
               + f" --workers {args.workers} --tasks {' '.join(args.tasks)}")
    # Rows of tasks not run now are kept from earlier runs, each with its own command.
    path = RESULTS / "expert_success.json"
    table: dict[str, dict] = json.loads(path.read_text())["tasks"] if path.exists() else {}
    for name in args.tasks:
        per_var = []
        for v in range(TASKS[name].variation_count):
            ok = [r[3] for r in results if r[0] == name and r[1] == v]
            per_var.append(float(np.mean(ok)))
        failures = [f"v{r[1]} seed {r[2]}: {r[4]}" for r in results if r[0] == name and not r[3]]
        seeds, commands, wall = args.seeds, [command], round(elapsed, 1)
        if args.seed_start:
            old = table.get(name)
            if old is None or old["seeds_per_variation"] != args.seed_start:
                raise SystemExit(f"{name}: --seed-start {args.seed_start} needs a row with seeds 0..{args.seed_start - 1}"
                                 f" (it has {old['seeds_per_variation'] if old else 'none'})")
            n_old = old["seeds_per_variation"]
            per_var = [(a * n_old + b * args.seeds) / (n_old + args.seeds) for a, b in zip(old["per_variation"], per_var)]
            failures = old["failures"] + failures
            seeds = n_old + args.seeds
            commands = old.get("commands", [old["command"]]) + commands
            wall = round(old["wall_s_of_run"] + elapsed, 1)
        table[name] = {"variations": len(per_var), "seeds_per_variation": seeds,
                       "min_success": min(per_var), "mean_success": float(np.mean(per_var)),
                       "per_variation": per_var, "failures": failures, "command": commands[-1],
                       "commands": commands, "machine": machine, "wall_s_of_run": wall}
    table = {k: table[k] for k in sorted(table)}
    RESULTS.mkdir(exist_ok=True)
    atomic_write_bytes(path, json.dumps({"tasks": table}, indent=1).encode())
    lines = [
        "# Expert success", "",
        "Each row: the expert's success over `seeds` seeds of every variation, from the command in",
        "`expert_success.json` (rows are updated by the run that names their task).", "",
        "| task | variations | seeds | min success over variations | mean success | failures |",
        "|---|---|---|---|---|---|",
    ]
    for name, row in table.items():
        lines.append(f"| {name} | {row['variations']} | {row['seeds_per_variation']} | {row['min_success']:.0%} "
                     f"| {row['mean_success']:.1%} | {len(row['failures'])} |")
    atomic_write_bytes(RESULTS / "expert_success.md", ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))


if __name__ == "__main__":
    main()
