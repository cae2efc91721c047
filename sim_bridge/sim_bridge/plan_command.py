"""`gravmad-sim plan`: instruction + simulated scene -> context, sub-tasks and sub-goals.

    gravmad-sim plan "open the bottom drawer" --task open_drawer --variation 0 --seed 0 \
        [--detector manual|som] [--selector offline|vlm] [--planner offline|llm] [--viz OUT]

The core's detector and planner on a scene the simulator builds (foundation_glue converts
at the boundary). Exit status 0 with a plan, 1 when the plan is refused (the reason is
printed); a usage error raises ValueError, which `gravmad-sim` prints as one line with
exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from gravmad_core.fileio import atomic_write_bytes
from gravmad_core.foundation.detector import DetectionError, SomDetector
from gravmad_core.foundation.llm import LlmError
from gravmad_core.foundation.pipeline import FoundationSettings, build_foundation
from gravmad_core.foundation.som import mosaic
from gravmad_core.foundation.viz import draw_context, draw_subgoals

from . import foundation_glue as glue
from .tasks import UnknownTaskError, make_task, task_class


def add_plan_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the `plan` subcommand to the `gravmad-sim` argparse dispatcher."""
    p = subparsers.add_parser(
        "plan", help="plan sub-goals for an instruction in a simulated scene",
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("instruction", help="the instruction, e.g. 'push the red button, then the blue button'")
    p.add_argument("--task", required=True, help="a task of `gravmad-sim list`")
    p.add_argument("--variation", type=int, default=0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--detector", choices=("manual", "som"), default="manual",
                   help="manual: the simulator's ground truth; som: Set-of-Mark on the four RGB-D cameras")
    p.add_argument("--selector", choices=("offline", "vlm"), default="offline",
                   help="how som picks the marks: the scene vocabulary, or a vision-language model")
    p.add_argument("--planner", choices=("offline", "llm"), default="offline")
    p.add_argument("--llm-config", metavar="YAML", help="LLM settings (base_url, model, api_key_env, timeout_s, "
                                                       "max_retries, cache_dir); GRAVMAD_LLM_* variables override")
    p.add_argument("--no-fallback", action="store_true",
                   help="refuse instead of falling back to offline when the model gives no usable answer")
    p.add_argument("--image-size", type=int, default=256, help="camera resolution, pixels")
    p.add_argument("--viz", metavar="OUT", help="folder to write som.png (the marks) and subgoals.png into")
    p.set_defaults(func=_plan_command)
    return p


def _plan_command(args: argparse.Namespace) -> None:
    status = run_plan(args)
    if status:
        sys.exit(status)


def _png(path: Path, rgb: np.ndarray) -> None:
    ok, data = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise OSError(f"cannot encode {path}")
    atomic_write_bytes(path, data.tobytes())


def run_plan(args: argparse.Namespace) -> int:
    """The `plan` subcommand: 0 with a plan, 1 when refused; ValueError on a usage error."""
    if not 32 <= args.image_size <= 1024:
        raise ValueError(f"--image-size must be in 32..1024, got {args.image_size}")
    try:
        task_class(args.task)
    except UnknownTaskError as e:
        raise ValueError(str(e)) from None
    detector, planner = build_foundation(FoundationSettings(args.detector, args.selector, args.planner,
                                                            args.llm_config, not args.no_fallback))
    out = Path(args.viz) if args.viz else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    world = glue.make_world(args.image_size)
    try:
        task = make_task(args.task, world, args.variation, args.seed)
        observation, _ = glue.observe(task)
        som_image = None
        try:
            if isinstance(detector, SomDetector):
                result = detector.run(args.instruction, observation)
                context = result.context
                som_image = mosaic(list(result.images.values()))
            else:
                context = detector.detect(args.instruction, observation)
        except (DetectionError, LlmError) as e:
            print(f"detection failed: {e}")
            return 1
        plan = planner.plan(args.instruction, context)
        print(f"task {task.name} variation {task.variation} seed {task.seed}; the task's own instruction: "
              f"{task.instruction!r}")
        print(context.describe())
        print(plan.describe())
        if out is not None:
            front = next(v for v in observation.views if v.name == "front")
            _png(out / "som.png", som_image if som_image is not None else draw_context(front, context))
            _png(out / "subgoals.png", draw_subgoals(front, plan))
            print(f"wrote {out / 'som.png'} and {out / 'subgoals.png'}")
        return 0 if plan.ok else 1
    finally:
        world.close()
