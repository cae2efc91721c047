"""Policy inference: milliseconds per keypose with the full DDPM chain and with DDIM, on
front-camera observations of the 8 first tasks, with 1 and 2 torch threads.

    .venv/bin/python benchmarks/inference_speed.py --checkpoint models/gravmad_base12 --observations 16

One keypose = what the policy node and `gravmad-sim eval` do per step (KeyposePredictor.predict):
the point cloud from RGB-D, its subsample, the GravMap of the sub-goal, the scene and
language encoding, and the denoising chain. The instruction's token embeddings are cached
after the first call (the model is frozen), as in an episode. Writes
benchmarks/results/inference_speed.{json,md}.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch

from gravmad_core.fileio import atomic_write_bytes
from gravmad_core.model.inference import KeyposePredictor
from sim_bridge.tasks import CORE_TASKS, TASKS, make_task
from sim_bridge.world.world import World

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"


def observations(n: int, seed: int) -> list[tuple]:
    """n (rgb, depth, K, T_base_cam, proprio row, instruction, sub-goal position) of task scenes."""
    rng = np.random.default_rng(seed)
    world = World(("front",), 256)
    out = []
    try:
        for k in range(n):
            name = CORE_TASKS[k % len(CORE_TASKS)]
            task = make_task(name, world, int(rng.integers(0, TASKS[name].variation_count)), int(rng.integers(0, 10_000)))
            frame = world.render(["front"])["front"]
            state = world.robot.state()
            goal = np.asarray(task.objects()[0].position, dtype=float)
            out.append((frame.rgb, frame.depth, frame.K, frame.T_base_cam,
                        (state.ee_position, state.ee_orientation, state.gripper_open), task.instruction, goal))
    finally:
        world.close()
    return out


def time_predictor(predictor: KeyposePredictor, obs: list[tuple], repeats: int) -> list[float]:
    """Milliseconds per predict() call (one warm-up call per observation, not timed)."""
    times = []
    for rgb, depth, K, T, (pos, quat, grip), instruction, goal in obs:
        proprio = np.repeat(predictor.proprio_row(pos, quat, grip)[None], predictor.history, axis=0)
        args = (rgb, depth, K, T, proprio, instruction, goal, 0.0, 1.0)
        predictor.predict(*args)
        for _ in range(repeats):
            t0 = time.perf_counter()
            predictor.predict(*args)
            times.append(1000 * (time.perf_counter() - t0))
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default=str(ROOT / "models" / "gravmad_base12"))
    parser.add_argument("--observations", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--steps", type=int, nargs="+", default=[100, 10, 5], help="sampling steps (100 = DDPM)")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--note", default="", help="about the machine's load, for the report")
    parser.add_argument("--out", default="inference_speed", help="report name under benchmarks/results/")
    args = parser.parse_args()
    obs = observations(args.observations, args.seed)
    rows = []
    for threads in args.threads:
        torch.set_num_threads(threads)
        for steps in args.steps:
            predictor = KeyposePredictor.from_checkpoint(args.checkpoint, steps)
            sampler = "DDPM" if steps >= predictor.policy.config.diffusion_steps else "DDIM"
            ms = time_predictor(predictor, obs, args.repeats)
            rows.append({"threads": threads, "steps": steps, "sampler": sampler, "calls": len(ms),
                         "median_ms": float(np.median(ms)), "mean_ms": float(np.mean(ms)),
                         "p95_ms": float(np.percentile(ms, 95))})
            print(rows[-1])
    command = "benchmarks/inference_speed.py " + " ".join(
        f"--{k.replace('_', '-')} {' '.join(map(str, v)) if isinstance(v, list) else v}"
        for k, v in vars(args).items() if k not in ("note", "checkpoint", "out"))
    checkpoint = os.path.relpath(args.checkpoint, ROOT)
    report = {"command": f".venv/bin/python {command} --checkpoint {checkpoint}", "machine": platform.machine(),
              "cpus": os.cpu_count(), "note": args.note, "rows": rows}
    RESULTS.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(RESULTS / f"{args.out}.json", json.dumps(report, indent=1).encode())
    lines = ["# Policy inference: milliseconds per keypose", "",
             f"`{report['command']}` on {report['machine']}, {report['cpus']} CPUs. {args.note}", "",
             f"{args.observations} front-camera observations of the 8 first tasks, {args.repeats} timed calls each "
             "after one warm-up; one call = point cloud, subsample, GravMap, encoders and the denoising chain.", "",
             "| torch threads | sampler | steps | median ms | mean ms | p95 ms |", "|---|---|---|---|---|---|"]
    lines += [f"| {r['threads']} | {r['sampler']} | {r['steps']} | {r['median_ms']:.1f} | {r['mean_ms']:.1f} | "
              f"{r['p95_ms']:.1f} |" for r in rows]
    atomic_write_bytes(RESULTS / f"{args.out}.md", ("\n".join(lines) + "\n").encode())


if __name__ == "__main__":
    main()
