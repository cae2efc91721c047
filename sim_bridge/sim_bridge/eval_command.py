"""`gravmad-sim eval`: roll checkpoints out in the simulated tasks and compare them (evaluation.py)."""

from __future__ import annotations

import argparse

from gravmad_core.foundation.pipeline import DETECTORS, PLANNERS, SELECTORS, FoundationSettings
from gravmad_core.motion import PlannerConfig

from .tasks import TASK_GROUPS, expand_tasks


def _eval(args: argparse.Namespace) -> None:
    from .eval_journal import remove_journal
    from .evaluation import EvalSettings, evaluate, report_table, write_report  # torch loads only for this command
    from .workers import WorkerError

    if args.resume and not args.out:
        raise SystemExit("--resume continues the evaluation journaled in --out: name that folder")
    settings = EvalSettings(expand_tasks(args.tasks), episodes=args.episodes, seeds=args.seeds, workers=args.workers,
                            sampling_steps=args.sampling_steps,
                            foundation=FoundationSettings(args.detector, args.selector, args.planner, args.llm_config),
                            gif_dir=args.gifs, rerun_dir=args.rerun, floor_lift_m=args.floor_lift_m, ray_address=args.ray_address)
    try:
        report = evaluate(args.checkpoint, settings, args.out, args.resume)
    except WorkerError as e:
        raise SystemExit(f"gravmad-sim eval: {e}") from None
    print(report_table(report))
    for name, m in report["models"].items():
        print(f"{name}: arm trajectories refused for the Panda's limits: {m['limit_refusals']}")
    if args.out:
        for path in write_report(report, args.out):
            print(f"wrote {path}")
        remove_journal(args.out)


def add_eval_parser(subparsers: argparse._SubParsersAction) -> None:
    """Add the `eval` subcommand to the `gravmad-sim` argparse dispatcher."""
    p = subparsers.add_parser("eval", help="roll checkpoints out in the simulated tasks and compare them")
    p.add_argument("--checkpoint", nargs="+", required=True, help="one or more checkpoint folders or methods (voxposer), compared")
    p.add_argument("--tasks", nargs="+", required=True,
                   help=f"task names, or groups of them: {', '.join(f'{g} ({len(t)})' for g, t in TASK_GROUPS.items())}")
    p.add_argument("--episodes", type=int, default=25, help="episodes per seed set and task")
    p.add_argument("--seeds", type=int, default=3, help="seed sets")
    p.add_argument("--workers", type=int, default=1, help="local processes")
    p.add_argument("--ray-address", metavar="ADDRESS",
                   help="run the episodes as Ray tasks on this cluster instead: auto (the one started here), "
                        "host:port, or ray://host:port")
    p.add_argument("--sampling-steps", type=int,
                   help="DDIM steps (default: the policy's fast_sampling_steps); the diffusion steps or more: DDPM")
    p.add_argument("--floor-lift-m", type=float, default=PlannerConfig.floor_lift_m,
                   help="how far a keypose that only the table, or only the held object, blocks may be lifted, m "
                        "(0: refuse it)")
    p.add_argument("--detector", choices=DETECTORS, default="manual")
    p.add_argument("--selector", choices=SELECTORS, default="offline", help="som mark selector")
    p.add_argument("--planner", choices=PLANNERS, default="offline")
    p.add_argument("--llm-config", metavar="YAML", help="LLM settings for --planner llm / --selector vlm")
    p.add_argument("--gifs", metavar="DIR", help="save a GIF of each task's first episode here")
    p.add_argument("--rerun", metavar="DIR", help="save a Rerun recording (.rrd) of each task's first episode here: "
                   "camera, scene cloud, sub-goals, GravMaps, keyposes, the hand's path, the outcome")
    p.add_argument("--out", metavar="DIR", help="write report.json, report.md and success.png here; each episode is "
                   "journaled there as it finishes")
    p.add_argument("--resume", action="store_true",
                   help="continue the unfinished evaluation journaled in --out (same settings and checkpoints)")
    p.set_defaults(func=_eval)
