"""Held-out precision against the number of DDIM steps: how few denoising steps a checkpoint
needs before its keyposes get worse (each step is most of a keypose's inference time).

    .venv/bin/python benchmarks/sampling_steps.py --checkpoint models/gravmad_base12 --steps 1 2 3 5 10
    .venv/bin/python benchmarks/sampling_steps.py --checkpoint A --validation-of B --steps 3 --out NAME

The held-out demos are the checkpoint's own (the last `val_episodes` of each recording of its
training config), or those of the checkpoint `--validation-of` names, so that two checkpoints
are scored on the same demos; scored as training validates: shares of positions within 1 cm
and rotations within 0.025, openness accuracy. Writes benchmarks/results/sampling_steps.{json,md}
(or --out).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from gravmad_core.fileio import atomic_write_bytes
from gravmad_core.model.checkpoint import load_checkpoint, read_checkpoint_meta
from gravmad_core.model.training import TrainConfig, validate, validation_set

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default=str(ROOT / "models" / "gravmad_base12"))
    parser.add_argument("--steps", type=int, nargs="+", default=[1, 2, 3, 5, 10])
    parser.add_argument("--validation-of", default=None,
                        help="score on this checkpoint's held-out demos (default: the checkpoint's own)")
    parser.add_argument("--out", default=str(RESULTS / "sampling_steps"))
    args = parser.parse_args()
    policy, meta = load_checkpoint(args.checkpoint)
    held_out_of = args.validation_of or args.checkpoint
    cfg = TrainConfig(**meta["train_config"])
    if args.validation_of:  # the other run's held-out episodes, read as this checkpoint's data settings
        other = TrainConfig(**read_checkpoint_meta(args.validation_of)["train_config"])
        cfg = dataclasses.replace(cfg, data=other.data, val_episodes=other.val_episodes)
    val = validation_set(cfg)
    loader = DataLoader(val, batch_size=cfg.batch_size)
    torch.set_num_threads(min(2, os.cpu_count() or 1))
    rows = []
    for steps in args.steps:
        scores = validate(policy, loader, steps)
        rows.append({"steps": steps, **scores})
        print(json.dumps(rows[-1]), flush=True)
    command = ("benchmarks/sampling_steps.py --checkpoint " + args.checkpoint
               + (f" --validation-of {args.validation_of}" if args.validation_of else "")
               + " --steps " + " ".join(map(str, args.steps))
               + (f" --out {args.out}" if args.out != str(RESULTS / "sampling_steps") else ""))
    report = {"command": command, "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
              "samples": len(val), "rows": rows}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out.with_suffix(".json"), json.dumps(report, indent=1).encode())
    lines = ["# Held-out precision against DDIM steps", "", f"`.venv/bin/python {report['command']}` on "
             f"{report['machine']}: {len(val)} held-out keyposes of {held_out_of}'s training data.", "",
             "| DDIM steps | positions within 1 cm, % | rotations within 0.025, % | openness accuracy, % |",
             "|---|---|---|---|"]
    lines += [f"| {r['steps']} | {100 * r['val_pos_lt_1cm']:.1f} | {100 * r['val_rot_lt_0.025']:.1f} | "
              f"{100 * r['val_open_acc']:.1f} |" for r in rows]
    atomic_write_bytes(out.with_suffix(".md"), ("\n".join(lines) + "\n").encode())


if __name__ == "__main__":
    main()
