"""The offline planner on hand-written paraphrases of every task (issue 16).

    .venv/bin/python benchmarks/paraphrases.py [--data benchmarks/data/paraphrases.yaml] [--tasks a,b] [--name paraphrases]

Data sets (hand-written, each committed before the parser was tuned on it, see their headers):
paraphrases.yaml (40 a task, 149 must-refuse), paraphrases_fresh.yaml (10 a task, 45),
paraphrases_heldout.yaml (5 a task, 26; never used for tuning).

For each task of the data file: its scene (variation, seed 0), the manual detector's context
(the simulator's ground truth), and the plan of the task's own template instruction there:
the reference. Every phrasing the task itself lists must give that plan (else the run stops:
the reference is not one). Each hand-written instruction is then planned in the same scene:
- correct: the same sub-goals (objects, references, gripper openness before and at, held
  object, position within 1 mm);
- refused: no plan, with the reason (a miss, never harmful);
- wrong: a plan with other sub-goals (the worst outcome: something else would be done).
Each must-refuse instruction must give a refused plan with a reason.

Writes benchmarks/results/NAME.{json,md}: figures by task, every miss with its reason, the
command and the machine.
"""

from __future__ import annotations

import argparse
import json
import platform
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from gravmad_core.fileio import atomic_write_bytes
from gravmad_core.foundation.context import Observation, Plan
from gravmad_core.foundation.detector import ManualDetector
from gravmad_core.foundation.planner import OfflinePlanner
from sim_bridge import foundation_glue as glue
from sim_bridge.tasks import TASKS, make_task

HERE = Path(__file__).parent
DATA = HERE / "data" / "paraphrases.yaml"
RESULTS = HERE / "results"
SEED = 0
POSITION_TOLERANCE = 0.001  # m


def same_subgoals(plan: Plan, reference: Plan) -> bool:
    """Whether a plan's sub-goals are the reference's (see the module docstring)."""
    if not plan.ok or len(plan.subgoals) != len(reference.subgoals):
        return False
    return all((g.object, g.reference, g.gripper_before, g.gripper_at, g.holding_after)
               == (r.object, r.reference, r.gripper_before, r.gripper_at, r.holding_after)
               and float(np.linalg.norm(g.position - r.position)) <= POSITION_TOLERANCE
               for g, r in zip(plan.subgoals, reference.subgoals))


def _steps(plan: Plan) -> list[str]:
    return [f"{g.action} {g.object}" + (f" -> {g.reference}" if g.reference else "") for g in plan.subgoals]


def run_task(world, planner: OfflinePlanner, name: str, spec: dict, refuse: list[dict]) -> dict:
    task = make_task(name, world, int(spec["variation"]), SEED)
    obs = Observation(ground_truth=glue.ground_truth(task), table_height=glue.TABLE_HEIGHT)
    context = ManualDetector().detect(task.instruction, obs)
    reference = planner.plan(task.instructions()[0], context)
    for own in task.instructions():
        if not same_subgoals(planner.plan(own, context), reference):
            raise RuntimeError(f"{name}: the task's own phrasing {own!r} does not plan as its template")
    rows = []
    for text in spec["instructions"]:
        plan = planner.plan(text, context)
        outcome = "correct" if same_subgoals(plan, reference) else ("refused" if not plan.ok else "wrong")
        rows.append({"text": text, "outcome": outcome, "error": plan.error,
                     "steps": _steps(plan) if outcome == "wrong" else None})
    refusals = []
    for item in refuse:
        plan = planner.plan(item["text"], context)
        refusals.append({"text": item["text"], "why": item["why"], "refused": not plan.ok and bool(plan.error),
                         "error": plan.error, "steps": _steps(plan) if plan.ok else None})
    counts = {k: sum(r["outcome"] == k for r in rows) for k in ("correct", "refused", "wrong")}
    return {"task": name, "variation": int(spec["variation"]), "seed": SEED, "template": task.instructions()[0],
            "reference": _steps(reference), "n": len(rows), **counts,
            "accuracy": counts["correct"] / max(len(rows), 1), "instructions": rows,
            "must_refuse": len(refusals), "refused_with_reason": sum(r["refused"] for r in refusals),
            "refusals": refusals}


def report(results: list[dict], elapsed_s: float, data: Path | None = None) -> tuple[dict, str]:
    n = sum(r["n"] for r in results)
    correct = sum(r["correct"] for r in results)
    wrong = sum(r["wrong"] for r in results)
    must = sum(r["must_refuse"] for r in results)
    refused = sum(r["refused_with_reason"] for r in results)
    summary = {"instructions": n, "correct": correct, "refused": n - correct - wrong, "wrong": wrong,
               "accuracy": correct / max(n, 1), "worst_task_accuracy": min(r["accuracy"] for r in results),
               "must_refuse": must, "refused_with_reason": refused, "elapsed_s": round(elapsed_s, 1),
               "machine": f"{platform.platform()}, {platform.processor() or platform.machine()}",
               "command": " ".join(shlex.quote(a) for a in [".venv/bin/python", "benchmarks/paraphrases.py", *sys.argv[1:]]),
               "data": str(data) if data is not None else None}
    lines = [
        "# Offline planner on hand-written paraphrases (benchmarks/paraphrases.py)", "",
        f"Manual detector (ground truth), seed {SEED}, one scene a task; a paraphrase is correct when its "
        "sub-goals are those of the task's template instruction in that scene.", "",
        f"Data: `{summary['data']}`. Command: `{summary['command']}`. Machine: {summary['machine']}; "
        f"{summary['elapsed_s']} s.", "",
        f"**Overall: {correct}/{n} correct ({100 * summary['accuracy']:.1f}%), {wrong} wrong plans, "
        f"{n - correct - wrong} refused; worst task {100 * summary['worst_task_accuracy']:.1f}%; "
        f"must-refuse: {refused}/{must} refused with a reason.**", "",
        "| task | variation | paraphrases | correct | refused | wrong | accuracy | must refuse | refused |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(f"| {r['task']} | {r['variation']} | {r['n']} | {r['correct']} | {r['refused']} | {r['wrong']} "
                     f"| {100 * r['accuracy']:.1f}% | {r['must_refuse']} | {r['refused_with_reason']} |")
    misses = [(r["task"], i) for r in results for i in r["instructions"] if i["outcome"] != "correct"]
    if misses:
        lines += ["", "## Misses", ""]
        lines += [f"- {t}: {i['outcome']}: {i['text']!r}: " + (i["error"] or "; ".join(i["steps"] or []))
                  for t, i in misses]
    planned = [(r["task"], x) for r in results for x in r["refusals"] if not x["refused"]]
    if planned:
        lines += ["", "## Must-refuse instructions that were planned", ""]
        lines += [f"- {t}: {x['text']!r} ({x['why']}): " + "; ".join(x["steps"] or []) for t, x in planned]
    return summary, "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--tasks", default="", help="comma-separated task names (default: every task in the data)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--name", default="paraphrases", help="the results' file name, without .json/.md")
    args = ap.parse_args(argv)
    data = yaml.safe_load(args.data.read_text())
    names = [t for t in args.tasks.split(",") if t] or list(data["tasks"])
    unknown = [t for t in names if t not in TASKS or t not in data["tasks"]]
    if unknown:
        raise SystemExit(f"unknown tasks (or not in {args.data}): {', '.join(unknown)}")
    world, planner, start = glue.make_world(64), OfflinePlanner(), time.time()
    try:
        results = [run_task(world, planner, n, data["tasks"][n], data.get("refuse", {}).get(n, [])) for n in names]
    finally:
        world.close()
    summary, md = report(results, time.time() - start, args.data)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(args.out / f"{args.name}.json",
                       json.dumps({"summary": summary, "tasks": results}, indent=1).encode())
    atomic_write_bytes(args.out / f"{args.name}.md", md.encode())
    print(md.split("\n## Misses")[0])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
