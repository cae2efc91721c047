"""Success of trained policies in the simulated tasks, side by side as the paper's tables:
combines `gravmad-sim eval --out DIR` reports made separately on the same episodes.

    .venv/bin/gravmad-sim eval --checkpoint models/gravmad_base12 --tasks ... --out runs/eval/gravmad
    .venv/bin/gravmad-sim eval --checkpoint runs/3dda_base4/checkpoint --tasks ... --out runs/eval/3dda
    .venv/bin/python benchmarks/policy_success.py --reports runs/eval/gravmad runs/eval/3dda \
        --labels GravMAD "3D Diffuser Actor" --note "..."

Writes benchmarks/results/policy_success/{report.json,report.md,success.png}.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sim_bridge.evaluation import combine_reports, load_reports, write_report

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reports", nargs="+", required=True, help="folders written by gravmad-sim eval --out")
    parser.add_argument("--labels", nargs="+", help="a name for each model, in the reports' order")
    parser.add_argument("--note", default="", help="what the reader must know: machine, load, departures")
    parser.add_argument("--first", nargs=2, type=int, metavar=("EPISODES", "SEEDS"),
                        help="use only the first EPISODES of the first SEEDS seed sets of each report "
                             "(to compare a larger evaluation with a smaller one on the episodes they share)")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "policy_success"))
    args = parser.parse_args()
    try:
        combined = combine_reports(load_reports(args.reports, args.first), args.labels)
    except ValueError as e:
        parser.error(str(e))
    p = combined["protocol"]
    preamble = (f"# Policy success in simulation\n\n{p['episodes']} episodes x {p['seeds']} seed sets per task, "
                f"detector {p['foundation']['detector']}, planner {p['foundation']['planner']}. {args.note}")
    for path in write_report(combined, args.out, preamble):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
