"""Expert success per task and variation over N seeds (issue: >= 95% of 20 seeds).

    .venv/bin/python benchmarks/expert_success.py --seeds 20 --workers 2

Updates the rows of the tasks it ran in benchmarks/results/expert_success.{json,md}.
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
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--tasks", nargs="*", default=sorted(TASKS))
    args = parser.parse_args()
    jobs = [(n, v, s) for n in args.tasks for v in range(TASKS[n].variation_count) for s in range(args.seeds)]
    start = time.perf_counter()
    with mp.get_context("forkserver").Pool(args.workers, _init) as pool:
        results = list(tqdm(pool.imap(_attempt, jobs, chunksize=4), total=len(jobs), desc="expert demos"))
    elapsed = time.perf_counter() - start
    machine = f"{platform.processor() or platform.machine()}, {mp.cpu_count()} cores"
    command = f"benchmarks/expert_success.py --seeds {args.seeds} --workers {args.workers} --tasks {' '.join(args.tasks)}"
    # Rows of tasks not run now are kept from earlier runs, each with its own command.
    path = RESULTS / "expert_success.json"
    table: dict[str, dict] = json.loads(path.read_text())["tasks"] if path.exists() else {}
    for name in args.tasks:
        per_var = []
        for v in range(TASKS[name].variation_count):
            ok = [r[3] for r in results if r[0] == name and r[1] == v]
            per_var.append(float(np.mean(ok)))
        failures = [f"v{r[1]} seed {r[2]}: {r[4]}" for r in results if r[0] == name and not r[3]]
        table[name] = {"variations": len(per_var), "seeds_per_variation": args.seeds,
                       "min_success": min(per_var), "mean_success": float(np.mean(per_var)),
                       "per_variation": per_var, "failures": failures, "command": command,
                       "machine": machine, "wall_s_of_run": round(elapsed, 1)}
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
