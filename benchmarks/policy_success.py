"""Success of trained policies in the simulated tasks, side by side as the paper's tables:
combines `gravmad-sim eval --out DIR` reports made separately on the same episodes, each model
also paired against the first (the episodes only one of the two solves, with a sign test).

    .venv/bin/gravmad-sim eval --checkpoint models/gravmad_base12 --tasks ... --out runs/eval/gravmad
    .venv/bin/gravmad-sim eval --checkpoint runs/3dda_base4/checkpoint --tasks ... --out runs/eval/3dda
    .venv/bin/python benchmarks/policy_success.py --reports runs/eval/gravmad runs/eval/3dda \
        --labels GravMAD "3D Diffuser Actor" --note "..."

Writes benchmarks/results/policy_success/{report.json,report.md,success.png}.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from scipy.stats import binomtest

from sim_bridge.evaluation import combine_reports, foundation_summary, load_reports, write_report

ROOT = Path(__file__).resolve().parent.parent


def paired(combined: dict) -> str:
    """Each model against the first on the episodes they share: the episodes only one of the two
    solves, and the two-sided sign test's p on those (a difference that chance explains has a large p)."""
    models = list(combined["models"])
    if len(models) < 2:
        return ""

    def outcomes(model: str) -> dict[tuple, bool]:
        return {(e["task"], e["variation"], e["seed"]): e["success"] for e in combined["models"][model]["episodes"]}

    first = outcomes(models[0])
    lines = ["", "", f"Paired against {models[0]}, episode by episode:", "",
             f"| model | episodes | only {models[0]} succeeds | only the model succeeds | sign test p |",
             "|---|---|---|---|---|"]
    for name in models[1:]:
        other = outcomes(name)
        shared = first.keys() & other.keys()
        a = sum(first[k] and not other[k] for k in shared)
        b = sum(other[k] and not first[k] for k in shared)
        p = binomtest(a, a + b, 0.5).pvalue if a + b else 1.0
        lines.append(f"| {name} | {len(shared)} | {a} | {b} | {p:.2g} |")
    return "\n".join(lines)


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
                f"{foundation_summary(combined)}. {args.note}"
                + paired(combined))
    for path in write_report(combined, args.out, preamble):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
