"""`gravmad train`: a policy from a YAML config (`gravmad-sim eval` rolls it out in the simulated tasks)."""

from __future__ import annotations

import argparse


def _run(args: argparse.Namespace) -> None:
    from .training import load_train_config, train  # torch and diffusers load only for this command

    cfg = load_train_config(args.config, out=args.out, steps=args.steps, policy_preset=args.preset)
    ckpt = train(cfg, resume=args.resume)
    print(f"checkpoint: {ckpt}")


def add_train_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("train", help="train a policy (GravMAD, an ablation, or 3D Diffuser Actor)")
    p.add_argument("--config", required=True, help="YAML training config (see configs/)")
    p.add_argument("--out", help="run folder (overrides the config's 'out')")
    p.add_argument("--steps", type=int, help="training steps (overrides the config)")
    p.add_argument("--preset", help="policy preset (overrides the config's policy_preset): gravmad, an ablation "
                   "(wo_gravmap, wo_gripper_map, wo_cost_map, wo_contrastive, wo_aux_losses, guided_rotation, "
                   "pointnet) or 3d_diffuser_actor")
    p.add_argument("--resume", action="store_true", help="continue from <out>/checkpoint")
    p.set_defaults(func=_run)
