"""The training dataset of 20 demos of each of the 8 tasks: time to record, to build (point
clouds, sub-goals, GravMap scene fields, the disk cache), and to load a batch of 8.

    .venv/bin/python benchmarks/dataset_build.py --demos 20 --workers 2

Recordings go to --data (kept between runs: an existing complete folder is reused), the
processed cache to a fresh temporary folder. Writes benchmarks/results/dataset_build.{json,md}.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np
from torch.utils.data import DataLoader

from gravmad_core.data.dataset import TASK, KeyposeDataset, write_stats
from gravmad_core.data.episodes import episode_paths
from gravmad_core.fileio import atomic_write_bytes
from sim_bridge.collect import CollectConfig, collect
from sim_bridge.tasks import CORE_TASKS, TASKS

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"


def record(data: Path, demos: int, workers: int) -> dict[str, float]:
    """Record `demos` demos of each task (front camera, 256x256) unless already there; seconds per task."""
    seconds = {}
    for task in CORE_TASKS:
        folder = data / task
        if len(episode_paths(folder)) >= demos and (folder / "dataset.json").exists():
            continue
        count = TASKS[task].variation_count
        spread = tuple(sorted(set(np.linspace(0, count - 1, min(demos, count)).round().astype(int).tolist())))
        start = time.perf_counter()
        collect(CollectConfig(task=task, episodes=demos, out=folder, variations=spread, workers=workers))
        seconds[task] = time.perf_counter() - start
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--demos", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--data", default=str(Path(tempfile.gettempdir()) / "gravmad_dataset_bench"))
    parser.add_argument("--batches", type=int, default=100)
    args = parser.parse_args()
    data = Path(args.data)
    recorded = record(data, args.demos, args.workers)
    folders = [data / t for t in CORE_TASKS]
    with tempfile.TemporaryDirectory() as cache:
        t0 = time.perf_counter()
        ds = KeyposeDataset(folders, cache_dir=cache)
        index_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        for i in range(len(ds)):
            ds[i]
        build_s = time.perf_counter() - t0
        write_stats(Path(cache) / "stats.json", ds.stats())
        cache_mb = sum(p.stat().st_size for p in Path(cache).glob("*.npz")) / 2**20
        fresh = KeyposeDataset(folders, cache_dir=cache)
        t0 = time.perf_counter()
        for i in range(len(fresh)):
            fresh[i]
        from_disk_s = time.perf_counter() - t0
        loader = DataLoader(fresh, batch_size=8, shuffle=True, num_workers=0)
        batch_ms = []
        while len(batch_ms) < args.batches:
            it = iter(loader)
            while len(batch_ms) < args.batches:
                t0 = time.perf_counter()
                try:
                    next(it)
                except StopIteration:
                    break
                batch_ms.append(1e3 * (time.perf_counter() - t0))
        per_task = Counter(ds[i][TASK] for i in range(len(ds)))
    machine = f"{platform.machine()}, shared 2-core development machine (other processes were running)"
    command = f"benchmarks/dataset_build.py --demos {args.demos} --workers {args.workers} --batches {args.batches}"
    result = {
        "command": command, "machine": machine, "episodes": len(ds.episodes), "samples": len(ds),
        "samples_per_task": dict(per_task), "record_s": {t: round(s, 1) for t, s in recorded.items()},
        "index_s": round(index_s, 2), "build_s": round(build_s, 1), "cache_mb": round(cache_mb, 1),
        "first_pass_from_disk_cache_s": round(from_disk_s, 1),
        "batch8_ms": {"median": statistics.median(batch_ms), "mean": statistics.mean(batch_ms),
                      "p95": float(np.percentile(batch_ms, 95)), "batches": len(batch_ms)},
    }
    atomic_write_bytes(RESULTS / "dataset_build.json", json.dumps(result, indent=1).encode())
    b = result["batch8_ms"]
    recorded_text = (f"{sum(recorded.values()):.0f} s for the tasks recorded in this run "
                     f"({', '.join(recorded) or 'none: all reused'})")
    lines = [
        "# Training dataset: build time and batch loading", "",
        f"`{command}` on {machine}.", "",
        f"- {result['episodes']} demos ({args.demos} per task, front camera 256x256): {recorded_text}.",
        f"- {result['samples']} samples (one per keyframe): " + ", ".join(f"{t} {n}" for t, n in sorted(per_task.items())) + ".",
        f"- Indexing (low-dim read, keyposes, sub-goals): {result['index_s']} s.",
        f"- Building every sample (point clouds, GravMap scene fields, a GravMap each, the disk cache of "
        f"{result['cache_mb']} MB): {result['build_s']} s.",
        f"- A fresh dataset's first pass from the disk cache: {result['first_pass_from_disk_cache_s']} s.",
        f"- A batch of 8 once cached (DataLoader, shuffled, 0 workers, each sample with a fresh training GravMap): "
        f"median {b['median']:.1f} ms, mean {b['mean']:.1f} ms, p95 {b['p95']:.1f} ms over {b['batches']} batches.",
    ]
    atomic_write_bytes(RESULTS / "dataset_build.md", ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))


if __name__ == "__main__":
    main()
