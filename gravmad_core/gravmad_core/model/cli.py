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
    import json

    from sim_bridge.evaluation import evaluate  # the simulator, imported by this command only

    from ..fileio import atomic_write_bytes

    report = evaluate(args.checkpoint, args.tasks, args.episodes, args.seeds, args.workers, args.sampling_steps)
    text = json.dumps(report, indent=1)
    if args.out:
        atomic_write_bytes(args.out, text.encode())
    print(text)


def add_eval_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("eval", help="roll a checkpoint out in the simulated tasks (manual context, offline planner)")
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--tasks", nargs="+", required=True)
    p.add_argument("--episodes", type=int, default=25, help="episodes per seed set")
    p.add_argument("--seeds", type=int, default=3, help="seed sets")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--sampling-steps", type=int, help="DDIM steps (default: the policy's fast_sampling_steps)")
    p.add_argument("--out", help="write the report (JSON) here")
    p.set_defaults(func=_eval)
