"""Detector -> planner -> composer against the experts, on fresh seeds of every task and variation.

    .venv/bin/python benchmarks/foundation_subgoals.py --seeds 3 --seed-start 1000 --workers 2

For each (task, variation, seed): the offline planner's sub-goals, with the manual detector
(ground truth) and with the som detector (Set-of-Mark over the four RGB-D cameras, offline
selector), against the reference sub-goals of the task's expert (foundation_glue.
expert_subgoals: its waypoints where the gripper changes or contact starts). Reported:
sequence correctness (right objects, order, gripper states), position error, som's
detection precision and recall, every phrasing of the instruction (paraphrases), and, with
the expert run and recorded, the sub-goal keyposes that keyposes.segment_episode (paper
Algorithm 4) discovers in that demo, as a second reference.

Writes benchmarks/results/foundation_subgoals.{json,md}.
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
from gravmad_core.foundation.detector import ManualDetector
from gravmad_core.foundation.planner import OfflinePlanner
from gravmad_core.foundation.selector import OfflineSelector, relevant_kinds
from gravmad_core.foundation.som import segment
from gravmad_core.foundation.vocabulary import kind_for_name
from gravmad_core.keyposes import segment_episode
from sim_bridge import foundation_glue as glue
from sim_bridge.expert import ExpertFailed, ExpertRunner
from sim_bridge.tasks import TASKS, make_task

RESULTS = Path(__file__).parent / "results"
APPROACH_FRAMES = 5  # the gripper "before" a discovered sub-goal: this many frames (0.25 s) earlier
_rig: tuple | None = None


def _init(image_size: int) -> None:
    global _rig
    _rig = (glue.make_world(image_size), ExpertRunner(), ManualDetector(), OfflineSelector(), OfflinePlanner())


def _sequence(plan, names) -> list:
    return [(names(g.object), names(g.reference) if g.reference else None, g.gripper_before, g.gripper_at)
            for g in plan.subgoals]


def _compare(plan, ref, names) -> dict:
    """Sequence correctness and per-sub-goal position errors (m) of a plan against a reference."""
    want = [(r.object, r.reference, r.gripper_before, r.gripper_at) for r in ref]
    correct = plan.ok and _sequence(plan, names) == want
    errors = [float(np.linalg.norm(g.position - r.position)) for g, r in zip(plan.subgoals, ref)] if correct else []
    return {"correct": bool(correct), "errors": errors, "actions": [g.action for g in plan.subgoals] if correct else [],
            "error": plan.error}


def _detection_scores(task, context, labels) -> dict:
    """Context precision (context objects that are what they are named) and recall (objects
    the instruction needs that are in the context, named right)."""
    gt = {o.name: o for o in task.objects()}
    handles = glue.handle_boxes(task)
    wanted = relevant_kinds(task.instruction)
    needed = {n for n in list(gt) + list(handles) if kind_for_name(n, dict(gt[n].attributes) if n in gt else {})
              in wanted}
    right = set()
    for o in context.objects:
        label = labels.get(o.name)
        if label is None:
            continue
        if o.kind == "cabinet":
            ok, label = label.split("/")[0] == "cabinet", "cabinet"
        else:
            truth = gt.get(label)
            ok = kind_for_name(label, dict(truth.attributes) if truth else {}) == o.kind
            if truth is not None and truth.color is not None and o.color is not None:
                ok &= truth.color == o.color
            if o.kind == "handle":
                ok &= label.split("/")[1] == f"drawer_{o.attributes.get('placement')}"
        if ok:
            right.add((o.name, label))
    found = {label for _, label in right}
    return {"context": len(context.objects), "true_positives": len(right), "needed": len(needed),
            "found": len(found & needed)}


def _recorder(world):
    """A tick callback recording the low-dim signals, and the log it fills."""
    log: dict[str, list] = {"gripper_open": [], "joint_velocities": [], "touch_force": [], "ee_position": []}

    def capture() -> None:
        s = world.robot.state()
        for k in log:
            log[k].append(np.asarray(getattr(s, k), dtype=np.float64))

    capture()
    return capture, log


def _discovered(task, log) -> list[tuple[np.ndarray, float, float]]:
    """The sub-goal keyposes segment_episode discovers in a recorded run, as (ee position (3,),
    gripper before, gripper at)."""
    low = {k: np.stack(v) for k, v in log.items()}
    seg = segment_episode(low["gripper_open"], low["joint_velocities"], low["touch_force"], task.kind.value)
    g = low["gripper_open"]
    return [(low["ee_position"][k], float(g[max(0, k - APPROACH_FRAMES)]), float(g[k])) for k in seg.subgoals]


def _attempt(job: tuple[str, int, int, bool]) -> dict:
    name, variation, seed, discover = job
    world, runner, manual, selector, planner = _rig
    task = make_task(name, world, variation, seed)
    obs, frames = glue.observe(task)
    out: dict = {"task": name, "variation": variation, "seed": seed, "instruction": task.instruction}
    # Plans first, from the scene as it starts; then the reference (some experts must run).
    ctx = manual.detect(task.instruction, obs)
    same = lambda n: n  # noqa: E731
    manual_plan = planner.plan(task.instruction, ctx)
    manual_paraphrases = [planner.plan(p, ctx) for p in task.instructions()]
    t0 = time.perf_counter()
    seg = segment(obs.views, obs.joint_positions)
    t_seg = time.perf_counter() - t0
    mark_names = glue.segment_labels(task, frames, seg)
    som_ctx = selector.select(task.instruction, seg, {})
    labels = glue.context_labels(som_ctx, mark_names, task)
    t0 = time.perf_counter()
    som_plan = planner.plan(task.instruction, som_ctx)
    t_plan = time.perf_counter() - t0
    som_paraphrases = []
    for p in task.instructions():
        c = selector.select(p, seg, {})
        som_paraphrases.append((planner.plan(p, c), glue.context_labels(c, mark_names, task).get))
    out["som_detection"] = _detection_scores(task, som_ctx, labels)
    out["som_marks"] = len(seg.marks)
    out["seconds"] = {"segment": t_seg, "plan": t_plan}
    capture, log = _recorder(world)
    try:
        if name in glue.STATIC_TASKS:
            ref = glue.expert_subgoals(task)
            if discover:
                runner.run(task, capture)
        else:
            ref = glue.expert_subgoals(task, runner, capture)
        ran = discover or name not in glue.STATIC_TASKS
        why = "" if not ran or task.success() else "expert finished but not done"
    except ExpertFailed as e:
        ref, why = None, str(e)
    out["reference_failure"] = why if ref is None else ""
    if ref is None:
        return out
    out["manual"] = _compare(manual_plan, ref, same)
    out["paraphrases_manual"] = [_compare(p, ref, same)["correct"] for p in manual_paraphrases]
    out["som"] = _compare(som_plan, ref, labels.get)
    out["paraphrases_som"] = [_compare(p, ref, names)["correct"] for p, names in som_paraphrases]
    if discover:
        demo = None if why else _discovered(task, log)
        out["discovered"] = None if demo is None else {
            "count": len(demo), "planned": len(manual_plan.subgoals),
            "errors": [float(np.linalg.norm(g.position - d[0])) for g, d in zip(manual_plan.subgoals, demo)],
            "grippers_match": [(g.gripper_before, g.gripper_at) == (d[1], d[2])
                               for g, d in zip(manual_plan.subgoals, demo)],
        }
        out["discovery_failure"] = why
    return out


def _pct(xs: list[bool]) -> float:
    return float(np.mean(xs)) if xs else float("nan")


def _cm(xs: list[float], q: float = 50) -> float:
    return float(np.percentile(xs, q) * 100) if xs else float("nan")


def summarize(results: list[dict], tasks: list[str]) -> dict:
    table = {}
    for name in tasks + ["all"]:
        rows = [r for r in results if name in ("all", r["task"]) and not r.get("reference_failure")]
        row: dict = {"scenes": len(rows),
                     "reference_failures": [f"{r['task']} v{r['variation']} s{r['seed']}: {r['reference_failure']}"
                                            for r in results if name in ("all", r["task"])
                                            and r.get("reference_failure")]}
        for det in ("manual", "som"):
            errs = [e for r in rows for e in r[det]["errors"]]
            row[det] = {"correct": _pct([r[det]["correct"] for r in rows]), "subgoals": len(errs),
                        "median_cm": _cm(errs), "p90_cm": _cm(errs, 90), "max_cm": _cm(errs, 100),
                        "failures": [f"v{r['variation']} s{r['seed']}: {r[det]['error']}" for r in rows
                                     if not r[det]["correct"]][:5]}
            by_action: dict[str, list[float]] = {}
            for r in rows:
                for a, e in zip(r[det]["actions"], r[det]["errors"]):
                    by_action.setdefault(a, []).append(e)
            row[det]["median_cm_by_action"] = {a: _cm(v) for a, v in sorted(by_action.items())}
            para = [ok for r in rows for ok in r[f"paraphrases_{det}"]]
            row[det]["paraphrases"] = {"phrasings": len(rows[0][f"paraphrases_{det}"]) if rows and name != "all"
                                       else None, "correct": _pct(para), "plans": len(para)}
        d = [r["som_detection"] for r in rows]
        tp, ctx, found, needed = (sum(x[k] for x in d) for k in ("true_positives", "context", "found", "needed"))
        row["som"]["precision"] = tp / ctx if ctx else float("nan")
        row["som"]["recall"] = found / needed if needed else float("nan")
        row["som"]["marks_per_scene"] = float(np.mean([r["som_marks"] for r in rows]))
        row["som"]["segment_s"] = float(np.mean([r["seconds"]["segment"] for r in rows]))
        disc = [r["discovered"] for r in rows if r.get("discovered")]
        if disc:
            same_len = [x for x in disc if x["planned"] == x["count"]]
            row["discovered"] = {
                "demos": len(disc), "same_count": len(same_len) / len(disc),
                "extra_last_keypose": sum(1 for x in disc if x["planned"] and x["count"] == x["planned"] + 1),
                "median_cm": _cm([e for x in same_len for e in x["errors"]]),
                "grippers_match": _pct([m for x in same_len for m in x["grippers_match"]]),
            }
        table[name] = row
    return table


def markdown(report: dict) -> str:
    t = report["tasks"]
    lines = [
        "# Detector, planner and composer against the experts", "",
        f"{report['scenes']} scenes, from these runs (each over its tasks' variations and fresh seeds; a "
        "later run replaces the scenes of the tasks it names):", "",
        *[f"- `{r['command']}` on {r['machine']}: {r['scenes']} scenes in {r['wall_s']:.0f} s" for r in report["runs"]],
        "", "Other processes shared the machine; times are indicative. For the issue-7 tasks the expert runs "
        "first (its towers and nested cups are read as they grow); scenes whose expert failed are left out "
        "and listed in the json (`reference_failures`).", "",
        "Reference: the experts' sub-goals (waypoints where the gripper changes or contact starts). A sequence is "
        "correct when the objects, their order and the gripper openness before/at every sub-goal match; position "
        "error is the distance from each planned sub-goal to the expert's (correct sequences).", "",
        "| task | scenes | manual correct | manual median / p90 error (cm) | som correct | som median / p90 "
        "error (cm) | som precision | som recall |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in t.items():
        m, s = r["manual"], r["som"]
        lines.append(f"| {name} | {r['scenes']} | {m['correct']:.1%} | {m['median_cm']:.1f} / {m['p90_cm']:.1f} | "
                     f"{s['correct']:.1%} | {s['median_cm']:.1f} / {s['p90_cm']:.1f} | {s['precision']:.1%} | "
                     f"{s['recall']:.1%} |")
    lines += ["", "Median error by sub-goal kind (cm), all tasks:", "",
              "| sub-goal | manual | som |", "|---|---|---|"]
    for a in t["all"]["manual"]["median_cm_by_action"]:
        lines.append(f"| {a} | {t['all']['manual']['median_cm_by_action'][a]:.1f} | "
                     f"{t['all']['som']['median_cm_by_action'].get(a, float('nan')):.1f} |")
    lines += ["", "Paraphrases: every phrasing of each task's instruction, planned in every scene:", "",
              "| task | phrasings | manual correct | som correct |", "|---|---|---|---|"]
    for name, r in t.items():
        if name != "all":
            lines.append(f"| {name} | {r['manual']['paraphrases']['phrasings']} | "
                         f"{r['manual']['paraphrases']['correct']:.1%} | {r['som']['paraphrases']['correct']:.1%} |")
    if "discovered" in t["all"]:
        lines += ["", "Against the sub-goal keyposes discovered in the recorded expert demo (keyposes.segment_episode, "
                  "paper Algorithm 4; manual detector):", "",
                  "| task | demos | same count | one more (the appended last keypose) | median error (cm) | "
                  "grippers match |", "|---|---|---|---|---|---|"]
        for name, r in t.items():
            d = r.get("discovered")
            if d:
                lines.append(f"| {name} | {d['demos']} | {d['same_count']:.1%} | {d['extra_last_keypose']} | "
                             f"{d['median_cm']:.1f} | {d['grippers_match']:.1%} |")
    lines += ["", f"som: {t['all']['som']['marks_per_scene']:.1f} marks per scene, segmentation "
              f"{t['all']['som']['segment_s']:.2f} s per scene (four 256x256 RGB-D views)."]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--seed-start", type=int, default=1000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--tasks", nargs="*", default=list(glue.PLANNED_TASKS))
    parser.add_argument("--image-size", type=int, default=256)
    parser.add_argument("--no-discovery", action="store_true", help="skip running and segmenting the expert demos")
    parser.add_argument("--variations", type=int, default=0,
                        help="at most this many variations a task, spread over its range (0: all)")
    args = parser.parse_args()

    def picked(n: str) -> list[int]:
        count = TASKS[n].variation_count
        if not args.variations or args.variations >= count:
            return list(range(count))
        return sorted(set(np.linspace(0, count - 1, args.variations).round().astype(int).tolist()))

    jobs = [(n, v, s, not args.no_discovery) for n in args.tasks for v in picked(n)
            for s in range(args.seed_start, args.seed_start + args.seeds)]
    start = time.perf_counter()
    with mp.get_context("forkserver").Pool(args.workers, _init, (args.image_size,)) as pool:
        results = list(tqdm(pool.imap(_attempt, jobs, chunksize=2), total=len(jobs), desc="scenes"))
    elapsed = time.perf_counter() - start
    command = (f"benchmarks/foundation_subgoals.py --seeds {args.seeds} --seed-start {args.seed_start} "
               f"--workers {args.workers}" + (" --no-discovery" if args.no_discovery else "")
               + (f" --variations {args.variations}" if args.variations else "")
               + f" --tasks {' '.join(args.tasks)}")
    machine = f"{platform.processor() or platform.machine()}, {mp.cpu_count()} cores"
    # Scenes of tasks not run now are kept from the earlier report, each run with its command.
    path = RESULTS / "foundation_subgoals.json"
    earlier = json.loads(path.read_text()) if path.exists() else {}
    runs = [r for r in earlier.get("runs", [{k: earlier[k] for k in ("command", "machine", "scenes", "wall_s")
                                              if k in earlier}] if earlier else [])
            if set(r.get("tasks", glue.STATIC_TASKS)) - set(args.tasks)]
    runs.append({"command": command, "machine": machine, "scenes": len(jobs), "wall_s": round(elapsed, 1),
                 "tasks": list(args.tasks)})
    kept = [r for r in earlier.get("scenes_detail", []) if r["task"] not in args.tasks]
    results = kept + results
    tasks = [n for n in TASKS if any(r["task"] == n for r in results)]
    report = {
        "runs": runs, "scenes": len(results), "tasks": summarize(results, tasks), "scenes_detail": results,
    }
    RESULTS.mkdir(exist_ok=True)
    atomic_write_bytes(RESULTS / "foundation_subgoals.json", json.dumps(report, indent=1).encode())
    text = markdown(report)
    atomic_write_bytes(RESULTS / "foundation_subgoals.md", text.encode())
    print(text)


if __name__ == "__main__":
    main()
