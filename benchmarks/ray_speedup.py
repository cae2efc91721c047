"""Evaluation on a Ray cluster of 1 and of 2 CPUs on this machine: the wall time of the same
episodes, the speed-up, and whether the outcomes are the local run's.

    .venv/bin/python benchmarks/ray_speedup.py --checkpoint models/gravmad_base12 --episodes 13

Each run is `gravmad-sim eval --ray-address` on a Ray head started for it (`ray start --head
--num-cpus N --block`, stopped after), `--episodes` episodes of each of the 8 first tasks, one seed
set (13 x 8 = 104 episodes); the wall time includes the workers' start (simulator and policy).
The local run (`--workers 1`) is the reference the outcomes must equal. Writes
benchmarks/results/ray_speedup.{json,md}.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from gravmad_core.fileio import atomic_write_bytes
from machine import cpu_model
from sim_bridge.tasks import CORE_TASKS

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
RAY = Path(sys.executable).with_name("ray")
ENV = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def evaluate(args: argparse.Namespace, out: Path, extra: list[str]) -> tuple[float, list[tuple]]:
    """Wall seconds of one evaluation, and its episodes' outcomes."""
    command = [sys.executable, "-m", "sim_bridge.cli", "eval", "--checkpoint", args.checkpoint, "--tasks", *CORE_TASKS,
               "--episodes", str(args.episodes), "--seeds", "1", "--out", str(out), *extra]
    start = time.perf_counter()
    subprocess.run(command, check=True, env=ENV, stdout=subprocess.DEVNULL, cwd=ROOT)
    wall = time.perf_counter() - start
    report = json.loads((out / "report.json").read_text())
    return wall, [(e["task"], e["seed"], e["success"], e["steps"], e["reason"])
                  for m in report["models"].values() for e in m["episodes"]]


def on_ray(args: argparse.Namespace, out: Path, cpus: int) -> tuple[float, list[tuple]]:
    port = free_port()
    head = subprocess.Popen([str(RAY), "start", "--head", "--block", "--num-cpus", str(cpus), "--port", str(port),
                             "--include-dashboard=false", "--disable-usage-stats"],
                            env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        while True:
            if head.poll() is not None:
                raise RuntimeError(f"`ray start --head` exited with {head.returncode}")
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.5)
        return evaluate(args, out, ["--ray-address", f"127.0.0.1:{port}"])
    finally:
        head.send_signal(signal.SIGINT)
        try:
            head.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", default="models/gravmad_base12", help="relative to the repository root")
    parser.add_argument("--episodes", type=int, default=13, help="per task (8 tasks, one seed set)")
    parser.add_argument("--out", default=str(RESULTS / "ray_speedup"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        # Token authentication (the pinned Ray's default), with a token the heads and clients share.
        token = Path(tmp) / "auth_token"
        token.write_text(secrets.token_hex(32))
        ENV.update(RAY_AUTH_MODE="token", RAY_AUTH_TOKEN_PATH=str(token))
        local_s, local = evaluate(args, Path(tmp) / "local", ["--workers", "1"])
        runs = {cpus: on_ray(args, Path(tmp) / f"ray{cpus}", cpus) for cpus in (1, 2)}
    result = {"checkpoint": args.checkpoint, "episodes": len(local), "tasks": list(CORE_TASKS),
              "machine": f"{cpu_model()}, {os.cpu_count()} CPUs",
              "local_1_worker_s": round(local_s, 1),
              "ray": {str(c): {"wall_s": round(s, 1), "same_outcomes_as_local": o == local}
                      for c, (s, o) in runs.items()},
              "speedup_2_vs_1": round(runs[1][0] / runs[2][0], 2),
              "success": sum(o[2] for o in local) / len(local), "argv": sys.argv[1:]}
    command = f".venv/bin/python benchmarks/ray_speedup.py {' '.join(sys.argv[1:])}"
    lines = [f"# Evaluation on Ray: 1 and 2 CPUs\n\n`{command}`\n\n{result['episodes']} episodes "
             f"({args.episodes} of each of {', '.join(CORE_TASKS)}, seed set 0), "
             f"`{args.checkpoint}`, on {result['machine']}; wall time of the whole command, workers' start "
             "included.\n", "| run | wall s | outcomes = local run's |", "|---|---|---|",
             f"| local, 1 worker | {result['local_1_worker_s']} | (the reference) |"]
    lines += [f"| Ray, {c} CPU(s) | {r['wall_s']} | {'yes' if r['same_outcomes_as_local'] else 'NO'} |"
              for c, r in result["ray"].items()]
    lines.append(f"\nSpeed-up of 2 Ray CPUs over 1: {result['speedup_2_vs_1']}x.")
    out = Path(args.out)
    atomic_write_bytes(out.with_suffix(".json"), json.dumps(result, indent=1).encode())
    atomic_write_bytes(out.with_suffix(".md"), ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))


if __name__ == "__main__":
    main()
