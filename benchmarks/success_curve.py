"""Success against training steps or demos per task: one line per run, from `gravmad-sim eval --out DIR`
reports made on the same episodes, each model of them a run's checkpoint at some step (or trained on some
number of demos a task).

    .venv/bin/python benchmarks/success_curve.py --reports runs/eval_a runs/eval_b \\
        --runs A A B --at 1500 3000 3000 --out benchmarks/results/position_frame
    .venv/bin/python benchmarks/success_curve.py --axis demos --reports d20 d40 d60 \\
        --runs GravMAD GravMAD GravMAD --at 20 40 60 --out benchmarks/results/demos_curve

--runs and --at name each model of the reports, in their order. Writes success_vs_<axis>.png and
success_vs_<axis>.md (average success per point, and the average of the base and novel tasks where the
report has them; with both, the plot draws them as two panels).
"""

from __future__ import annotations

import argparse
import math
from collections import defaultdict
from pathlib import Path

from gravmad_core.fileio import atomic_write_bytes
from gravmad_core.viz.figures import new_figure, save_png
from sim_bridge.evaluation import combine_reports, foundation_summary, load_reports

AXES = {"steps": ("training step", "training step (batch 8)"), "demos": ("demos a task", "demos per task")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reports", nargs="+", required=True, help="folders written by gravmad-sim eval --out")
    parser.add_argument("--runs", nargs="+", required=True, help="the run of each model, in the reports' order")
    parser.add_argument("--axis", choices=sorted(AXES), default="steps", help="what --at counts")
    parser.add_argument("--at", nargs="+", type=int, required=True,
                        help="each model's training step (--axis steps) or demos a task (--axis demos)")
    parser.add_argument("--first", nargs=2, type=int, metavar=("EPISODES", "SEEDS"),
                        help="use only the first EPISODES of the first SEEDS seed sets of each report "
                             "(to compare a larger evaluation with a smaller one on the episodes they share)")
    parser.add_argument("--out", required=True)
    parser.add_argument("--note", default="", help="what the reader must know: the runs, the commands")
    args = parser.parse_args()
    if not len(args.runs) == len(args.at) == len(args.reports):
        parser.error("give one run and one --at value per report")
    try:
        combined = combine_reports(load_reports(args.reports, args.first),
                                   [f"{r}@{a}" for r, a in zip(args.runs, args.at)])
    except ValueError as e:
        parser.error(str(e))
    tasks = combined["protocol"]["tasks"]
    curves: dict[str, list[tuple[int, float, float, float]]] = defaultdict(list)
    for (run, at), model in zip(zip(args.runs, args.at), combined["models"].values()):
        group = {g: 100 * model["groups"][g]["success"] if g in model["groups"] else float("nan")
                 for g in ("base", "novel")}
        curves[run].append((at, 100 * model["average_success"], group["base"], group["novel"]))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    column, label = AXES[args.axis]
    p = combined["protocol"]
    lines = [f"# Success against {label}\n\n{p['episodes']} episodes x {p['seeds']} seed sets of "
             f"{len(tasks)} tasks ({', '.join(tasks)}), {foundation_summary(combined)}. {args.note}\n",
             f"| run | {column} | average % | base % | novel % |", "|---|---|---|---|---|"]
    groups = [(i, g) for i, g in ((2, "base 12"), (3, "novel 8"))
              if not any(math.isnan(pt[i]) for pts in curves.values() for pt in pts)] or [(1, "all tasks")]
    fig, axes = new_figure(1, len(groups), figsize=(4.2 * len(groups), 3.4), squeeze=False)
    for run, points in curves.items():
        points.sort()
        lines += [f"| {run} | {x} | {a:.1f} | {b:.1f} | {n:.1f} |" for x, a, b, n in points]
        for ax, (i, _) in zip(axes[0], groups):
            ax.plot([pt[0] for pt in points], [pt[i] for pt in points], marker="o", label=run)
    for ax, (_, title) in zip(axes[0], groups):
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(AXES[args.axis][1])
        ax.set_ylabel("success %")
        ax.set_ylim(0, 100)
        ax.legend(fontsize=8)
    name = f"success_vs_{args.axis}"
    save_png(fig, out / f"{name}.png")
    atomic_write_bytes(out / f"{name}.md", ("\n".join(lines) + "\n").encode())
    print(f"wrote {out / (name + '.png')} and {out / (name + '.md')}")

if __name__ == "__main__":
    main()
