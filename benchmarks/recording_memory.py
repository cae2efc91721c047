"""Peak resident memory of a recording process (one episode in memory at a time).

    .venv/bin/python benchmarks/recording_memory.py --episodes 20

Records `--episodes` meat_off_grill demos with two worker processes, front camera only and
all four cameras, and reports the largest peak RSS of a recording process. Writes
benchmarks/results/recording_memory.{json,md}.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import platform
import tempfile
from pathlib import Path

from gravmad_core.fileio import atomic_write_bytes
from sim_bridge.collect import CollectConfig, collect
from sim_bridge.world.cameras import default_camera_specs

RESULTS = Path(__file__).parent / "results"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for cameras in (("front",), tuple(default_camera_specs())):
            out = Path(tmp) / str(len(cameras))
            report = collect(CollectConfig(task="meat_off_grill", episodes=args.episodes, out=out,
                                           cameras=cameras, workers=2))
            size = sum(p.stat().st_size for p in out.glob("episode_*.npz"))
            rows.append({"cameras": list(cameras), "episodes": report.kept, "peak_rss_mb": round(report.peak_rss_mb),
                         "mb_on_disk": round(size / 1e6, 2)})
    report = {"command": f"benchmarks/recording_memory.py --episodes {args.episodes}",
              "machine": f"{platform.processor() or platform.machine()}, {mp.cpu_count()} cores", "rows": rows}
    RESULTS.mkdir(exist_ok=True)
    atomic_write_bytes(RESULTS / "recording_memory.json", json.dumps(report, indent=1).encode())
    lines = ["# Recording memory", "", f"`{report['command']}` on {report['machine']} (meat_off_grill, 2 workers).", "",
             "| cameras | demos | peak RSS of a recording process, MB | MB on disk |", "|---|---|---|---|"]
    lines += [f"| {'+'.join(r['cameras'])} | {r['episodes']} | {r['peak_rss_mb']} | {r['mb_on_disk']} |" for r in rows]
    atomic_write_bytes(RESULTS / "recording_memory.md", ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))


if __name__ == "__main__":
    main()
