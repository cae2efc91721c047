"""`gravmad viz keyposes|gravmap|rerun`: the command group of the viz package."""

from __future__ import annotations

import argparse
from pathlib import Path


def cmd_keyposes(args: argparse.Namespace) -> None:
    from .keyposes import plot_keypose_timeline

    out = args.out or f"{Path(args.episode).stem}_keyposes.png"
    plot_keypose_timeline(args.episode, out)
    print(f"wrote {out}")


def cmd_gravmap(args: argparse.Namespace) -> None:
    from dataclasses import replace

    from ..data.dataset import DatasetConfig
    from .gravmap import plot_gravmap

    cfg = DatasetConfig()
    cfg = replace(cfg, gravmap=replace(cfg.gravmap, maps=args.maps))
    out = args.out or f"{Path(args.episode).stem}_gravmap_{args.keyframe}.png"
    plot_gravmap(args.episode, out, args.keyframe, cfg)
    print(f"wrote {out}")


def cmd_rerun(args: argparse.Namespace) -> None:
    from .rerun_episode import episode_to_rerun

    out = args.out or f"{Path(args.episode).stem}.rrd"
    episode_to_rerun(args.episode, out)
    print(f"wrote {out} (open it with: rerun {out})")


def add_viz_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register `viz` and its subcommands on the `gravmad` parser's subparsers."""
    viz = subparsers.add_parser("viz", help="pictures of keyposes, sub-goals and GravMaps (PNG); Rerun recordings")
    sub = viz.add_subparsers(dest="viz_command", required=True)
    k = sub.add_parser("keyposes", help="timeline of gripper, touch and joint speed with keyposes and sub-goals")
    k.add_argument("episode", help="an episode file (episode_NNNNN.npz)")
    k.add_argument("--out", help="PNG path (default: <episode>_keyposes.png here)")
    k.set_defaults(func=cmd_keyposes)
    g = sub.add_parser("gravmap", help="cost and gripper maps of a sample's sub-goal over the scene")
    g.add_argument("episode", help="an episode file (episode_NNNNN.npz)")
    g.add_argument("--keyframe", type=int, default=0, help="which sample of the episode (0 = first observation)")
    g.add_argument("--maps", choices=("full", "no_cost", "no_gripper"), default="full", help="GravMap variant")
    g.add_argument("--out", help="PNG path (default: <episode>_gravmap_<keyframe>.png here)")
    g.set_defaults(func=cmd_gravmap)
    r = sub.add_parser("rerun", help="a recorded episode as a Rerun recording: camera, depth, hand path, keyposes")
    r.add_argument("episode", help="an episode file (episode_NNNNN.npz)")
    r.add_argument("--out", help=".rrd path (default: <episode>.rrd here)")
    r.set_defaults(func=cmd_rerun)
