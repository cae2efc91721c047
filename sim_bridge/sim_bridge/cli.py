"""`gravmad-sim`: the simulated world from the command line (tasks, demos, recording, planning in a
simulated scene, policy evaluation): every command that needs the simulator."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from gravmad_core.command import run_command
from gravmad_core.data.dataset import source_paths
from gravmad_core.data.episodes import FolderBusyError
from gravmad_core.fileio import write_gif

from .collect import CollectConfig, CollectionError, collect
from .eval_command import add_eval_parser
from .expert import ExpertFailed, ExpertRunner
from .plan_command import add_plan_parser
from .tasks import TASKS, UnknownTaskError, make_task, task_class
from .world.cameras import default_camera_specs
from .world.world import World


def _int_list(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(",") if v != "")
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None


def _cameras(text: str) -> tuple[str, ...]:
    names = tuple(c for c in text.split(",") if c)
    known = default_camera_specs()
    bad = [c for c in names if c not in known]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown camera(s) {bad}; known: {','.join(known)}")
    return names


def cmd_list(_: argparse.Namespace) -> None:
    for name, cls in sorted(TASKS.items()):
        print(f"{name:32s} variations={cls.variation_count:3d} kind={cls.kind.value:8s} max_steps={cls.max_steps}")


def cmd_collect(args: argparse.Namespace) -> None:
    cfg = CollectConfig(
        task=args.task, episodes=args.episodes, out=Path(args.out), variations=args.variations,
        seed_start=args.seed_start, cameras=args.cameras, image_size=args.image_size, workers=args.workers,
        ray_address=args.ray_address, resume=args.resume,
    )
    start = time.perf_counter()
    report = collect(cfg)
    minutes = (time.perf_counter() - start) / 60
    print(f"kept {report.kept} demos of {args.task} in {args.out} "
          f"({report.failed} failed attempts, {(report.kept - report.kept_before) / minutes:.1f} demos/min)")


def cmd_demo(args: argparse.Namespace) -> None:
    """Run one expert demo headless and save the front camera as a GIF."""
    task_class(args.task)
    world = World(("front",), args.image_size)
    runner = ExpertRunner()
    task = make_task(args.task, world, args.variation, args.seed)
    frames = [world.render()["front"].rgb]

    def grab() -> None:
        frames.append(world.render()["front"].rgb)

    print(f"task {args.task} variation {args.variation} seed {args.seed}: \"{task.instruction}\"")
    start = time.perf_counter()
    try:
        runner.run(task, grab)
    except ExpertFailed as e:
        raise CollectionError(str(e)) from None
    elapsed = time.perf_counter() - start
    out = Path(args.gif)
    write_gif(out, frames[::2])
    print(f"success: {task.success()}  sim time {world.time:.1f} s  wall {elapsed:.1f} s  gif: {out}")
    if not task.success():
        sys.exit(1)


def cmd_scenes(args: argparse.Namespace) -> None:
    """A contact sheet of every task's first variation, front camera, with its name."""
    import cv2
    import imageio.v3 as iio

    world = World(("front",), args.image_size)
    tiles = []
    for name in sorted(TASKS):
        make_task(name, world, 0, args.seed)
        tile = np.ascontiguousarray(world.render()["front"].rgb)
        cv2.putText(tile, name, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        tiles.append(tile)
    cols = 4
    blank = np.full_like(tiles[0], 255)
    tiles += [blank] * (-len(tiles) % cols)
    rows = [np.concatenate(tiles[i:i + cols], axis=1) for i in range(0, len(tiles), cols)]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(out, np.concatenate(rows, axis=0))
    print(f"wrote {out}")


def cmd_export(args: argparse.Namespace) -> None:
    from gravmad_core.data.lerobot import CODEBASE_VERSION, export_lerobot  # pyarrow and PyAV: only here

    summary = export_lerobot(source_paths(args.sources), args.out)
    print(f"wrote {args.out}: a LeRobot {CODEBASE_VERSION} dataset of {summary.episodes} episodes, {summary.frames} "
          f"keyframes, {summary.tasks} tasks; features: {', '.join(summary.features)}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gravmad-sim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list the tasks").set_defaults(func=cmd_list)

    c = sub.add_parser("collect", help="record successful expert demos")
    c.add_argument("--task", required=True)
    c.add_argument("--episodes", type=int, required=True)
    c.add_argument("--out", required=True, help="an empty or new folder")
    c.add_argument("--variations", type=_int_list, default=(), help="e.g. 0,2 (default: all, in turn)")
    c.add_argument("--seed-start", type=int, default=0)
    c.add_argument("--cameras", type=_cameras, default=("front",), help="comma-separated, e.g. front,wrist")
    c.add_argument("--image-size", type=int, default=256)
    c.add_argument("--workers", type=int, default=1, help="local processes")
    c.add_argument("--ray-address", metavar="ADDRESS",
                   help="record on this Ray cluster instead: auto (the one started here), host:port, or "
                        "ray://host:port")
    c.add_argument("--resume", action="store_true",
                   help="finish the interrupted recording in --out (the same request); without it --out must be empty")
    c.set_defaults(func=cmd_collect)

    d = sub.add_parser("demo", help="run one expert demo and save a GIF of the front camera")
    d.add_argument("--task", default="push_buttons")
    d.add_argument("--variation", type=int, default=0)
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--image-size", type=int, default=256)
    d.add_argument("--gif", default="runs/demo/front.gif")
    d.set_defaults(func=cmd_demo)

    s = sub.add_parser("scenes", help="save a contact sheet of every task's scene (front camera)")
    s.add_argument("--out", default="docs/tasks.png")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--image-size", type=int, default=256)
    s.set_defaults(func=cmd_scenes)

    e = sub.add_parser("export", help="write recorded demos as a LeRobot dataset (v3.0: parquet, AV1 video, meta)")
    e.add_argument("sources", nargs="+", help="recording folders (gravmad-sim collect --out) or episode files")
    e.add_argument("--format", choices=["lerobot"], default="lerobot")
    e.add_argument("--out", required=True, help="the dataset folder to write (must not exist)")
    e.set_defaults(func=cmd_export)

    add_plan_parser(sub)
    add_eval_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> None:
    run_command("gravmad-sim", build_parser().parse_args(argv),
                (CollectionError, UnknownTaskError, FolderBusyError, ValueError, OSError))


if __name__ == "__main__":
    main()
