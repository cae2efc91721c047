"""`gravmad train` (a policy from a YAML config) and `gravmad eval` (a checkpoint in the simulated tasks)."""

from __future__ import annotations

import argparse


def _run(args: argparse.Namespace) -> None:
    from .training import load_train_config, train  # torch and diffusers load only for this command

    cfg = load_train_config(args.config, out=args.out, steps=args.steps)
    ckpt = train(cfg, resume=args.resume)
    print(f"checkpoint: {ckpt}")


def add_train_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("train", help="train a policy (GravMAD, an ablation, or 3D Diffuser Actor)")
    p.add_argument("--config", required=True, help="YAML training config (see configs/)")
    p.add_argument("--out", help="run folder (overrides the config's 'out')")
    p.add_argument("--steps", type=int, help="training steps (overrides the config)")
    p.add_argument("--resume", action="store_true", help="continue from <out>/checkpoint")
    p.set_defaults(func=_run)


def _eval(args: argparse.Namespace) -> None:
    from sim_bridge.evaluation import EvalSettings, evaluate, report_table, write_report  # the simulator, here only

    from ..foundation.pipeline import FoundationSettings

    settings = EvalSettings(tuple(args.tasks), args.episodes, args.seeds, args.workers, args.sampling_steps,
                            FoundationSettings(args.detector, args.selector, args.planner, args.llm_config),
                            args.gifs)
    report = evaluate(args.checkpoint, settings)
    print(report_table(report))
    if args.out:
        for path in write_report(report, args.out):
            print(f"wrote {path}")


def add_eval_parser(subparsers: argparse._SubParsersAction) -> None:
    from ..foundation.pipeline import DETECTORS, PLANNERS, SELECTORS

    p = subparsers.add_parser("eval", help="roll checkpoints out in the simulated tasks and compare them")
    p.add_argument("--checkpoint", nargs="+", required=True, help="one or more checkpoint folders, compared")
    p.add_argument("--tasks", nargs="+", required=True)
    p.add_argument("--episodes", type=int, default=25, help="episodes per seed set and task")
    p.add_argument("--seeds", type=int, default=3, help="seed sets")
    p.add_argument("--workers", type=int, default=1, help="processes")
    p.add_argument("--sampling-steps", type=int,
                   help="DDIM steps (default: the policy's fast_sampling_steps); the diffusion steps or more: DDPM")
    p.add_argument("--detector", choices=DETECTORS, default="manual")
    p.add_argument("--selector", choices=SELECTORS, default="offline", help="som mark selector")
    p.add_argument("--planner", choices=PLANNERS, default="offline")
    p.add_argument("--llm-config", metavar="YAML", help="LLM settings for --planner llm / --selector vlm")
    p.add_argument("--gifs", metavar="DIR", help="save a GIF of each task's first episode here")
    p.add_argument("--out", metavar="DIR", help="write report.json, report.md and success.png here")
    p.set_defaults(func=_eval)
