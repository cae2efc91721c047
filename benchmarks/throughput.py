"""Recording throughput, render time, disk use and memory on this machine.

    .venv/bin/python benchmarks/throughput.py --demos-per-task 10

For the front camera alone and for all four cameras, with one and two worker processes,
records `--demos-per-task` demos of each of the tasks through `collect` (the CLI's code
path) and reports demos per minute, MB per 20 demos, and peak RSS. Also times one frame
of each camera. Writes benchmarks/results/throughput.{json,md}.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from gravmad_core.fileio import atomic_write_bytes
from sim_bridge.collect import CollectConfig, collect
from sim_bridge.tasks import TASKS, make_task
from sim_bridge.world.cameras import default_camera_specs
from sim_bridge.world.world import World

RESULTS = Path(__file__).parent / "results"
ALL_CAMERAS = tuple(default_camera_specs())


def render_times(frames: int = 50) -> dict[str, float]:
    """Mean ms to render one 256x256 RGB-D-segmentation frame, per camera (open_drawer scene)."""
    world = World(ALL_CAMERAS, 256)
    make_task("open_drawer", world, 1, 0)
    out = {}
    for name, cam in world.cameras.items():
        cam.render()
        start = time.perf_counter()
        for _ in range(frames):
            cam.render()
        out[name] = 1000 * (time.perf_counter() - start) / frames
    world.close()
    return out


def run_config(cameras: tuple[str, ...], workers: int, per_task: int) -> dict:
    rows, seconds, demos, peak_rss = {}, 0.0, 0, 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for name in sorted(TASKS):
            out = Path(tmp) / name
            start = time.perf_counter()
            report = collect(CollectConfig(task=name, episodes=per_task, out=out, cameras=cameras, workers=workers))
            elapsed = time.perf_counter() - start
            size = sum(p.stat().st_size for p in out.glob("episode_*.npz"))
            rows[name] = {"demos_per_min": round(60 * per_task / elapsed, 1),
                          "mb_per_20_demos": round(20 * size / per_task / 1e6, 2), "failed": report.failed}
            seconds += elapsed
            demos += per_task
            peak_rss = max(peak_rss, report.peak_rss_mb)
    return {"cameras": list(cameras), "workers": workers, "demos": demos,
            "demos_per_min": round(60 * demos / seconds, 1), "peak_rss_mb_per_process": round(peak_rss),
            "tasks": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--demos-per-task", type=int, default=10)
    args = parser.parse_args()
    renders = render_times()
    configs = [run_config(cams, w, args.demos_per_task)
               for cams in (("front",), ALL_CAMERAS) for w in (1, 2)]
    report = {
        "command": f"benchmarks/throughput.py --demos-per-task {args.demos_per_task}",
        "machine": f"{platform.processor() or platform.machine()}, {mp.cpu_count()} cores, no GPU",
        "image_size": 256, "render_ms_per_frame": {k: round(v, 2) for k, v in renders.items()},
        "configs": configs,
    }
    RESULTS.mkdir(exist_ok=True)
    atomic_write_bytes(RESULTS / "throughput.json", json.dumps(report, indent=1).encode())
    lines = [
        "# Recording throughput", "",
        f"`{report['command']}` on {report['machine']}; images 256x256; "
        f"{args.demos_per_task} demos of each of the {len(TASKS)} tasks per row.", "",
        "| cameras | workers | demos/min | MB per 20 demos (mean over tasks, max) | peak RSS of a recording process, MB |",
        "|---|---|---|---|---|",
    ]
    for c in configs:
        mb = [r["mb_per_20_demos"] for r in c["tasks"].values()]
        lines.append(f"| {'+'.join(c['cameras'])} | {c['workers']} | {c['demos_per_min']} | {np.mean(mb):.1f}, {max(mb):.1f} "
                     f"| {c['peak_rss_mb_per_process']} |")
    lines += ["", "Render time per 256x256 frame (RGB, depth, segmentation), ms: "
              + ", ".join(f"{k} {v:.1f}" for k, v in report["render_ms_per_frame"].items()),
              "",
              "Per task (front camera, 2 workers):", "", "| task | demos/min | MB per 20 demos |", "|---|---|---|"]
    front2 = next(c for c in configs if c["cameras"] == ["front"] and c["workers"] == 2)
    for name, r in front2["tasks"].items():
        lines.append(f"| {name} | {r['demos_per_min']} | {r['mb_per_20_demos']} |")
    atomic_write_bytes(RESULTS / "throughput.md", ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))


if __name__ == "__main__":
    main()
