"""The offline plan of every task's own instructions, every variation, as digests (issue 16).

    .venv/bin/python benchmarks/template_plans.py            # check against benchmarks/results/template_plans.json
    .venv/bin/python benchmarks/template_plans.py --write    # record the current plans there
    .venv/bin/python benchmarks/template_plans.py --dump OUT.json   # every plan in full, to diff two commits

The trained policy is given the offline planner's sub-goals for the tasks' own phrasings, so a
parser change must leave them exactly as they are. For each task, variation and seed (0, 1):
the manual detector's context, and the plan of each of the task's instructions(): sub-tasks'
action, object, reference, gripper openness before and at, held object, position (rounded to
1 um) and text, or the refusal. One sha256 digest per task and variation; --check lists those
that changed and exits 1.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

from gravmad_core.fileio import atomic_write_bytes
from gravmad_core.foundation.context import Observation
from gravmad_core.foundation.detector import ManualDetector
from gravmad_core.foundation.planner import OfflinePlanner
from sim_bridge import foundation_glue as glue
from sim_bridge.tasks import TASKS, LayoutError, make_task

RESULTS = Path(__file__).parent / "results" / "template_plans.json"
SEEDS = (0, 1)


def plans() -> dict[str, dict]:
    """'task/variation/seed/instruction' -> the plan as data."""
    world, planner, out = glue.make_world(64), OfflinePlanner(), {}
    try:
        for name, cls in TASKS.items():
            for v in range(cls.variation_count):
                for seed in SEEDS:
                    try:
                        task = make_task(name, world, v, seed)
                    except LayoutError as e:
                        out[f"{name}/{v}/{seed}"] = {"layout_error": str(e)}
                        continue
                    obs = Observation(ground_truth=glue.ground_truth(task), table_height=glue.TABLE_HEIGHT)
                    ctx = ManualDetector().detect(task.instruction, obs)
                    for text in task.instructions():
                        plan = planner.plan(text, ctx)
                        out[f"{name}/{v}/{seed}/{text}"] = {"ok": plan.ok, "error": plan.error, "goals": [
                            [g.action, g.object, g.reference, g.gripper_before, g.gripper_at, g.holding_after,
                             [round(float(x), 6) for x in g.position], g.text] for g in plan.subgoals]}
    finally:
        world.close()
    return out


def digests(all_plans: dict[str, dict]) -> dict[str, str]:
    groups: dict[str, list] = {}
    for key in sorted(all_plans):
        task, variation = key.split("/")[:2]
        groups.setdefault(f"{task}/{variation}", []).append([key, all_plans[key]])
    return {k: hashlib.sha256(json.dumps(v, sort_keys=True).encode()).hexdigest()[:16] for k, v in groups.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="record the current plans' digests")
    ap.add_argument("--dump", type=Path, help="also write every plan in full to this file")
    args = ap.parse_args(argv)
    current = plans()
    if args.dump:
        atomic_write_bytes(args.dump, json.dumps(current, indent=0, sort_keys=True).encode())
    found = digests(current)
    refused = sum(1 for p in current.values() if p.get("ok") is False)
    print(f"{len(current)} plans over {len(found)} task variations; {refused} refused")
    if args.write:
        atomic_write_bytes(RESULTS, json.dumps({"plans": len(current), "refused": refused, "seeds": list(SEEDS),
                                                "digests": found}, indent=1).encode())
        return 0
    recorded = json.loads(RESULTS.read_text())["digests"]
    changed = sorted(k for k in recorded.keys() | found.keys() if recorded.get(k) != found.get(k))
    for k in changed:
        print(f"changed: {k}")
    print("every template plan as recorded" if not changed else f"{len(changed)} task variations changed")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
