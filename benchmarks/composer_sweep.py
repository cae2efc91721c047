"""Does the composed spot move smoothly with the scene? Each task's reference objects moved in
1 cm steps over +-10 cm along x and along y, the plan composed again at every step.

    .venv/bin/python benchmarks/composer_sweep.py [--tasks ...] [--steps 10]

For each task (variation 0, seed 0, manual detector, offline planner), every object that a
sub-goal names (its object or its reference) is moved as a whole: a part moves with the object
it belongs to and that object's other parts (`cabinet/drawer_top/handle`: the cabinet, its
drawers and handles), the rest of the scene staying. Between neighbouring steps,
each sub-goal's jump is the distance its position moved; a jump over 3 cm is allowed only where
the plan is refused at one of the two steps (the spot became infeasible) or picks other objects
there. Writes benchmarks/results/composer_sweep.{json,md} and docs/composer_sweep.png.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import time
from pathlib import Path

import numpy as np

from gravmad_core.fileio import atomic_write_bytes
from gravmad_core.foundation.context import SceneContext
from gravmad_core.foundation.detector import ManualDetector
from gravmad_core.foundation.planner import OfflinePlanner
from gravmad_core.viz.figures import new_figure, save_png
from sim_bridge import foundation_glue as glue
from sim_bridge.tasks import TASKS, make_task

ROOT = Path(__file__).resolve().parent.parent
JUMP_M = 0.03  # the bound on a jump between neighbouring 1 cm steps


def moved(ctx: SceneContext, name: str, shift: np.ndarray) -> SceneContext:
    """The context with `name` and its parts (names under `name/`) moved by `shift` (3,)."""
    return dataclasses.replace(ctx, objects=tuple(
        dataclasses.replace(o, position=o.position + shift) if o.name == name or o.name.startswith(name + "/")
        else o for o in ctx.objects))


def sweep(planner: OfflinePlanner, instruction: str, ctx: SceneContext, name: str, axis: int,
          steps: int) -> dict:
    """The plan at each 1 cm step of `name` along `axis`; jumps between neighbours."""
    base = planner.plan(instruction, ctx)
    sequence = [(g.action, g.object, g.reference) for g in base.subgoals]
    positions, states = [], []  # per step: (K, 3) or None; "ok" / "refused" / "other objects"
    for k in range(-steps, steps + 1):
        shift = np.zeros(3)
        shift[axis] = 0.01 * k
        plan = planner.plan(instruction, moved(ctx, name, shift))
        if not plan.ok:
            positions.append(None), states.append("refused")
        elif [(g.action, g.object, g.reference) for g in plan.subgoals] != sequence:
            positions.append(None), states.append("other objects")
        else:
            positions.append(np.array([g.position for g in plan.subgoals])), states.append("ok")
    jumps, excused = [], 0
    for a, b in zip(positions, positions[1:]):
        if a is None or b is None:
            excused += 1
            jumps.append(None)
        else:
            jumps.append(float(np.max(np.linalg.norm(b - a, axis=1))))
    measured = [j for j in jumps if j is not None]
    return {"object": name, "axis": "xyz"[axis], "states": states, "jumps_m": jumps,
            "max_jump_m": max(measured, default=0.0), "over": sum(j > JUMP_M for j in measured),
            "excused": excused}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--tasks", nargs="*", default=sorted(TASKS))
    parser.add_argument("--steps", type=int, default=10, help="1 cm steps each way")
    args = parser.parse_args()
    start = time.perf_counter()
    world, detector, planner = glue.make_world(64), ManualDetector(), OfflinePlanner()
    rows = {}
    try:
        for task_name in args.tasks:
            task = make_task(task_name, world, 0, 0)
            obs, _ = glue.observe(task)
            ctx = detector.detect(task.instruction, obs)
            plan = planner.plan(task.instruction, ctx)
            references = sorted({n.split("/")[0] for g in plan.subgoals for n in (g.object, g.reference) if n})
            rows[task_name] = {"instruction": task.instruction, "sweeps": [
                sweep(planner, task.instruction, ctx, ref, axis, args.steps) for ref in references for axis in (0, 1)]}
    finally:
        world.close()
    seconds = time.perf_counter() - start
    command = f"benchmarks/composer_sweep.py --steps {args.steps} --tasks {' '.join(args.tasks)}"
    out = {"command": command, "machine": f"{platform.machine()}, 2-core development machine",
           "seconds": round(seconds, 1), "jump_bound_m": JUMP_M, "tasks": rows}
    results = ROOT / "benchmarks" / "results"
    atomic_write_bytes(results / "composer_sweep.json", json.dumps(out, indent=1).encode())
    lines = ["# Composed spots as the scene moves (benchmarks/composer_sweep.py)", "",
             f"`{command}` on {out['machine']}, {seconds:.0f} s. Each object a sub-goal names moved as a whole in 1 cm "
             f"steps over +-{args.steps} cm along x and y; a jump is the largest move of any sub-goal between "
             f"neighbouring steps; over {100 * JUMP_M:.0f} cm counts unless the plan was refused or picked other "
             "objects at one of the two steps (excused).", "",
             "| task | object | axis | max jump (cm) | jumps > 3 cm | excused steps |", "|---|---|---|---|---|---|"]
    for task_name, row in rows.items():
        for s in row["sweeps"]:
            lines.append(f"| {task_name} | {s['object']} | {s['axis']} | {100 * s['max_jump_m']:.1f} | {s['over']} | "
                         f"{s['excused']} |")
    total = sum(s["over"] for r in rows.values() for s in r["sweeps"])
    lines += ["", f"**Jumps over {100 * JUMP_M:.0f} cm: {total}.**"]
    atomic_write_bytes(results / "composer_sweep.md", ("\n".join(lines) + "\n").encode())
    fig, ax = new_figure(1, 1, figsize=(12, 5))
    labels = [f"{t}: {s['object']} {s['axis']}" for t, r in rows.items() for s in r["sweeps"]]
    ax.bar(np.arange(len(labels)), [100 * s["max_jump_m"] for r in rows.values() for s in r["sweeps"]])
    ax.axhline(100 * JUMP_M, color="red", lw=1, label="3 cm")
    ax.set_xticks(np.arange(len(labels)), labels, rotation=90, fontsize=5)
    ax.set_ylabel("largest jump between 1 cm steps (cm)")
    ax.legend()
    save_png(fig, ROOT / "docs" / "composer_sweep.png")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
