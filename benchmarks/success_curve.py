"""Success against training steps: one line per run, from `gravmad-sim eval --out DIR` reports made
on the same episodes, each model of them a checkpoint of a run at some step.

    .venv/bin/python benchmarks/success_curve.py --reports runs/eval_a runs/eval_b \\
        --runs A A B --steps 1500 3000 3000 --out benchmarks/results/position_frame

--runs and --steps name each model of the reports, in their order. Writes
success_vs_steps.png and success_vs_steps.md (average success per point, and the average of
the base and novel tasks where the report has them).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

from gravmad_core.fileio import atomic_write_bytes
from gravmad_core.viz.figures import new_figure, save_png
from sim_bridge.evaluation import combine_reports


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reports", nargs="+", required=True, help="folders written by gravmad-sim eval --out")
    parser.add_argument("--runs", nargs="+", required=True, help="the run of each model, in the reports' order")
    parser.add_argument("--steps", nargs="+", type=int, required=True, help="the training step of each model")
    parser.add_argument("--out", required=True)
    parser.add_argument("--note", default="", help="what the reader must know: the runs, the commands")
    args = parser.parse_args()
    if len(args.runs) != len(args.steps):
        parser.error("give one run and one step per model")
    reports = [json.loads((Path(r) / "report.json").read_text()) for r in args.reports]
    try:
        combined = combine_reports(reports, [f"{r}@{s}" for r, s in zip(args.runs, args.steps)])
    except ValueError as e:
        parser.error(str(e))
    tasks = combined["protocol"]["tasks"]
    curves: dict[str, list[tuple[int, float, float, float]]] = defaultdict(list)
    for (run, step), model in zip(zip(args.runs, args.steps), combined["models"].values()):
        group = {g: 100 * model["groups"][g]["success"] if g in model["groups"] else float("nan")
                 for g in ("base", "novel")}
        curves[run].append((step, 100 * model["average_success"], group["base"], group["novel"]))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    p = combined["protocol"]
    lines = [f"# Success against training steps\n\n{p['episodes']} episodes x {p['seeds']} seed sets of "
             f"{len(tasks)} tasks ({', '.join(tasks)}), detector {p['foundation']['detector']}, planner "
             f"{p['foundation']['planner']}. {args.note}\n", "| run | step | average % | base % | novel % |", "|---|---|---|---|---|"]
    fig, ax = new_figure(1, 1, figsize=(5.5, 3.6))
    for run, points in curves.items():
        points.sort()
        lines += [f"| {run} | {s} | {a:.1f} | {b:.1f} | {n:.1f} |" for s, a, b, n in points]
        ax.plot([s for s, *_ in points], [a for _, a, *_ in points], marker="o", label=run)
    ax.set_xlabel("training step (batch 8)")
    ax.set_ylabel("average success %")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=8)
    save_png(fig, out / "success_vs_steps.png")
    atomic_write_bytes(out / "success_vs_steps.md", ("\n".join(lines) + "\n").encode())
    print(f"wrote {out / 'success_vs_steps.png'} and {out / 'success_vs_steps.md'}")


if __name__ == "__main__":
    main()
