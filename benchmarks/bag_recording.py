"""What recording the graph costs: the main job's episode with and without `--record`, and the
bag it writes; then the two MCAP writers the issue names, on that bag's own messages.

    .venv/bin/python benchmarks/bag_recording.py --pairs 5 --out benchmarks/results/bag_recording

Each pair runs scripts/main.sh's command (without the set-up) once plain and once with
`--record`, in alternating order, so that a slow spell of the machine falls on both; the episode
time is the policy's own (the RunEpisode result). The writers: every message of the last bag,
read with rosbags and written again (a) by rosbags' rosbag2 writer (MCAP storage, a bag folder)
and (b) by mcap's own writer with the ROS 2 profile and zstd chunks (what the recorder uses,
gravmad_nodes.bags.BagWriter), both with rosbags' definitions; each output is then decoded by
mcap_ros2 from its schemas alone, as Foxglove does. Writes <out>.json and <out>.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

from machine import cpu_model
from main_job_under_load import main_job_command, one_run
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from gravmad_core.fileio import atomic_write_bytes
from gravmad_nodes.bags import BagWriter, summarize
from gravmad_nodes.ros_types import typestore_for

ROOT = Path(__file__).resolve().parent.parent
RECORDER_CPU = re.compile(r"\(recorder CPU ([\d.]+) s\)")  # the recorder's last line, when it closes the bag


def write_with_rosbags(messages: list, connections: dict, out: Path) -> Path:
    """rosbags' rosbag2 writer, MCAP storage: a bag folder (metadata.yaml + the .mcap)."""
    store = typestore_for(connections.values())
    writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    channels = {topic: writer.add_connection(topic, msgtype, typestore=store) for topic, msgtype in connections.items()}
    for topic, timestamp, data in messages:
        writer.write(channels[topic], timestamp, data)
    writer.close()
    return out


def write_with_mcap(messages: list, connections: dict, out: Path) -> Path:
    """mcap's writer, ROS 2 profile, zstd chunks (gravmad_nodes.bags.BagWriter): one .mcap file."""
    writer = BagWriter(out.with_suffix(".mcap"))
    for topic, msgtype in connections.items():
        writer.add_topic(topic, msgtype)
    for topic, timestamp, data in messages:
        writer.write(topic, timestamp, data)
    return writer.close()


def decode_all(mcap_file: Path) -> int:
    with open(mcap_file, "rb") as f:
        return sum(1 for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())


def compare_writers(bag: Path, scratch: Path) -> dict:
    with Reader(bag) as reader:
        connections = {c.topic: c.msgtype for c in reader.connections}
        messages = [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]
    results = {}
    for name, write in (("rosbags", lambda out: write_with_rosbags(messages, connections, out)),
                        ("mcap", lambda out: write_with_mcap(messages, connections, out))):
        t0 = time.perf_counter()
        written = write(scratch / name)
        seconds = time.perf_counter() - t0
        mcap_file = next(written.glob("*.mcap")) if written.is_dir() else written
        results[name] = {"write_s": round(seconds, 3), "us_per_message": round(1e6 * seconds / len(messages), 1),
                         "mb": round(mcap_file.stat().st_size / 1e6, 1), "decoded_by_mcap_ros2": decode_all(mcap_file),
                         "rosbag2_folder": (written / "metadata.yaml").is_file() if written.is_dir() else False}
    return {"messages": len(messages), "mb_of_messages": round(sum(len(m[2]) for m in messages) / 1e6, 1),
            "writers": results}


def markdown(report: dict) -> str:
    m, b, w = report["machine"], report["bag"], report["writers"]
    lines = [f"# Recording the graph: +{report['overhead_percent']:.1f}% on the episode's wall time", "",
             f"`{report['command']}`", "", f"Machine: {m['nproc']} CPUs ({m['cpu']}), Python {m['python']}.", "",
             f"The main job (`{' '.join(report['job'])}`), {len(report['pairs'])} pairs of runs, alternating "
             "plain and `--record BAG`; episode s: the policy's own timing of the episode.", "",
             "recorder CPU s: the recorder process's CPU time, start-up to shutdown (the whole job's run).", "",
             "| pair | plain episode s | recorded episode s | plain success | recorded success | recorder CPU s |",
             "|---|---|---|---|---|---|"]
    for i, p in enumerate(report["pairs"], 1):
        lines.append(f"| {i} | {p['plain']['episode_s']} | {p['recorded']['episode_s']} | "
                     f"{p['plain']['success']} | {p['recorded']['success']} | {p['recorded'].get('recorder_cpu_s')} |")
    lines += ["", f"Median episode: {report['plain_median_s']:.2f} s plain, {report['recorded_median_s']:.2f} s "
                  f"recorded: **{report['overhead_percent']:+.1f}%** (target <= +10%); median of the pairs' "
                  f"differences {report['paired_median_s']:+.2f} s.", "",
              f"## The bag of the last recorded run: {b['messages']} messages on {len(b['topics'])} topics, "
              f"{b['duration_s']:.1f} s of the graph's clock, {b['mb']:.1f} MB", "",
              "| topic | type | messages |", "|---|---|---|",
              *(f"| {t} | {v['type']} | {v['count']} |" for t, v in sorted(b["topics"].items())), "",
              f"## MCAP writers on that bag's {w['messages']} messages ({w['mb_of_messages']} MB)", "",
              "| library | write s | us a message | file MB | decoded by mcap_ros2 | rosbag2 folder (metadata.yaml) |",
              "|---|---|---|---|---|---|"]
    for name, r in w["writers"].items():
        lines.append(f"| {name} | {r['write_s']} | {r['us_per_message']} | {r['mb']} | {r['decoded_by_mcap_ros2']} | "
                     f"{'yes' if r['rosbag2_folder'] else 'no'} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=5)
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per run")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "bag_recording")
    args = parser.parse_args(argv)
    job = main_job_command(ROOT)
    scratch = Path(tempfile.mkdtemp(prefix="bag_recording."))
    try:
        pairs = []
        for i in range(args.pairs):
            pair = {}
            for kind in (("plain", "recorded") if i % 2 == 0 else ("recorded", "plain")):
                cmd = [*job, "--gif", str(scratch / "front.gif")]
                if kind == "recorded":
                    (scratch / "bag.mcap").unlink(missing_ok=True)
                    cmd += ["--record", str(scratch / "bag.mcap")]
                pair[kind] = one_run(cmd, ROOT, args.timeout, scratch / "runs.log")
                if kind == "recorded":
                    cpu = RECORDER_CPU.findall((scratch / "runs.log").read_text(errors="replace"))
                    pair[kind]["recorder_cpu_s"] = float(cpu[-1]) if cpu else None
                print(f"pair {i + 1} {kind}: {pair[kind]['episode_s']} s, success {pair[kind]['success']}", flush=True)
            pairs.append(pair)
        summary = summarize(scratch / "bag.mcap")
        plain = statistics.median(p["plain"]["episode_s"] for p in pairs)
        recorded = statistics.median(p["recorded"]["episode_s"] for p in pairs)
        report = {
            "command": " ".join([".venv/bin/python benchmarks/bag_recording.py", *(argv if argv is not None else sys.argv[1:])]),
            "machine": {"cpu": cpu_model(), "nproc": os.cpu_count(), "python": platform.python_version()},
            "job": [Path(a).name if a.startswith("/") else a for a in job], "pairs": pairs,
            "plain_median_s": plain, "recorded_median_s": recorded, "overhead_percent": 100 * (recorded / plain - 1),
            "paired_median_s": statistics.median(p["recorded"]["episode_s"] - p["plain"]["episode_s"] for p in pairs),
            "bag": {"messages": summary.messages, "duration_s": summary.duration_s, "mb": summary.size_bytes / 1e6,
                    "topics": {t: {"type": s.type, "count": s.count} for t, s in summary.topics.items()}},
            "writers": compare_writers(scratch / "bag.mcap", scratch / "writers"),
        }
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(args.out.with_suffix(".json"), json.dumps(report, indent=1).encode())
    atomic_write_bytes(args.out.with_suffix(".md"), markdown(report).encode())
    print(markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
