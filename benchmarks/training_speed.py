"""Training speed: iterations per second (batch 8) of the shipped configurations on the
recorded base-task demos, split into data loading, forward and backward + optimizer.

    .venv/bin/python benchmarks/training_speed.py --steps 30 --threads 2

Needs the four base tasks' demos in data/ (see configs/train_gravmad_base4.yaml). The
first 5 steps warm up and are not timed. Writes benchmarks/results/training_speed.{json,md}.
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
from torch.utils.data import DataLoader

from gravmad_core.data.dataset import DatasetConfig, KeyposeDataset
from gravmad_core.fileio import atomic_write_bytes
from gravmad_core.gravmap import GravMapConfig
from gravmad_core.model.configuration_gravmad import preset
from gravmad_core.model.policies import make_policy
from gravmad_core.model.training import WithNegatives, load_train_config

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
CONFIGS = ("configs/train_gravmad_base4.yaml", "configs/train_3dda_base4.yaml")
WARMUP = 5


def measure(config: str, steps: int) -> dict:
    cfg = load_train_config(ROOT / config)
    policy_cfg = preset(cfg.policy_preset, **cfg.policy)
    data_cfg = DatasetConfig(num_points=cfg.num_points, history=policy_cfg.proprio_history,
                             gravmap=GravMapConfig(maps=policy_cfg.gravmap_variant), seed=cfg.seed)
    paths = [p for folder in cfg.data for p in sorted((ROOT / folder).glob("episode_*.npz"))]
    data = WithNegatives(KeyposeDataset(paths, data_cfg, train=True),
                         policy_cfg.contrastive_negatives if policy_cfg.contrastive else 0, cfg.seed)
    bounds = data_cfg.bounds_for("")
    torch.manual_seed(0)
    policy = make_policy(policy_cfg, bounds.lower, bounds.upper).train()
    optimizer = torch.optim.AdamW(policy.parameters(), lr=cfg.lr)
    loader = iter(DataLoader(data, batch_size=cfg.batch_size, shuffle=True, generator=torch.Generator().manual_seed(0)))
    split = {"data": [], "forward": [], "backward": []}
    for step in range(WARMUP + steps):
        t0 = time.perf_counter()
        batch = {k: v.float() if torch.is_tensor(v) and v.is_floating_point() else v for k, v in next(loader).items()}
        t1 = time.perf_counter()
        loss, _ = policy.compute_loss(batch)
        t2 = time.perf_counter()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        t3 = time.perf_counter()
        if step >= WARMUP:
            for key, dt in zip(split, (t1 - t0, t2 - t1, t3 - t2)):
                split[key].append(dt)
    total = np.sum([split[k] for k in split], axis=0)
    return {"config": config, "preset": cfg.policy_preset, "batch_size": cfg.batch_size, "steps_timed": steps,
            "it_per_s": float(1 / np.mean(total)), "s_per_it_median": float(np.median(total)),
            **{f"{k}_s_median": float(np.median(v)) for k, v in split.items()},
            "parameters": sum(p.numel() for p in policy.parameters() if p.requires_grad)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--note", default="", help="about the machine's load, for the report")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rows = [measure(c, args.steps) for c in CONFIGS]
    for r in rows:
        print(r)
    command = f".venv/bin/python benchmarks/training_speed.py --steps {args.steps} --threads {args.threads}"
    report = {"command": command, "machine": platform.machine(), "cpus": os.cpu_count(), "note": args.note,
              "rows": rows}
    RESULTS.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(RESULTS / "training_speed.json", json.dumps(report, indent=1).encode())
    lines = ["# Training speed", "", f"`{command}` on {report['machine']}, {report['cpus']} CPUs, "
             f"{args.threads} torch threads. {args.note}", "",
             "| config | preset | batch | it/s | s/it (median) | data s | forward s | backward + step s | parameters |",
             "|---|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['config']} | {r['preset']} | {r['batch_size']} | {r['it_per_s']:.2f} | {r['s_per_it_median']:.2f} | "
              f"{r['data_s_median']:.2f} | {r['forward_s_median']:.2f} | {r['backward_s_median']:.2f} | "
              f"{r['parameters']:,} |" for r in rows]
    atomic_write_bytes(RESULTS / "training_speed.md", ("\n".join(lines) + "\n").encode())


if __name__ == "__main__":
    main()
