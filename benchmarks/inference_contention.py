"""What slows the policy's inference in the graph: Python work in another thread of the process
(as rclpy's callbacks take the GIL), other processes on the cores, or the idle graph beside it.

    .venv/bin/python benchmarks/inference_contention.py --observations 8

Times KeyposePredictor.predict (as inference_speed.py, 2 torch threads) alone; beside a thread
that holds the GIL for --burst-ms every 1/--burst-hz s (the policy node receives about 120
messages a second at rest: four camera parts, the joint state and /clock at 20 Hz); beside
--processes processes each busy --duty of the time; beside the idle graph (`gravmad-bringup
--graph sim` on demand, the shipped model, nothing asked of it); and alone again. Writes
benchmarks/results/inference_contention.{json,md} and the graph's log to runs/inference_contention.log.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import random
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from fuzz_graph import sim_graph_commands
from gravmad_core.fileio import atomic_write_bytes
from gravmad_core.model.inference import KeyposePredictor
from inference_speed import observations, time_predictor
from machine import cpu_model

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"


def _busy(seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def _gil_holder(stop: threading.Event, hz: float, burst_s: float) -> None:
    while not stop.is_set():
        _busy(burst_s)
        time.sleep(max(0.0, 1.0 / hz - burst_s))


def _load(started, stop, duty: float) -> None:
    started.release()
    while not stop.is_set():
        _busy(0.01 * duty)
        time.sleep(0.01 * (1.0 - duty))


def beside_thread(hz: float, burst_s: float) -> Callable[[Callable[[], list[float]]], list[float]]:
    def run(measure):
        stop = threading.Event()
        thread = threading.Thread(target=_gil_holder, args=(stop, hz, burst_s), daemon=True)
        thread.start()
        try:
            return measure()
        finally:
            stop.set()
            thread.join()
    return run


def beside_processes(count: int, duty: float) -> Callable[[Callable[[], list[float]]], list[float]]:
    def run(measure):
        spawn = mp.get_context("spawn")
        started, stop = spawn.Semaphore(0), spawn.Event()
        procs = [spawn.Process(target=_load, args=(started, stop, duty)) for _ in range(count)]
        for p in procs:
            p.start()
        for _ in procs:  # a spawned process imports this module first: seconds of CPU, not the load
            started.acquire()
        try:
            return measure()
        finally:
            stop.set()
            for p in procs:
                p.join()
    return run


def beside_graph(checkpoint: str, log: Path, settle_s: float) -> Callable[[Callable[[], list[float]]], list[float]]:
    def run(measure):
        from gravmad_nodes.bringup import Bringup

        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 101)))
        _, commands = sim_graph_commands(checkpoint)
        with open(log, "w") as out:
            graph = Bringup(commands, shutdown_timeout=20.0, out=out)
            graph.start()
            try:
                time.sleep(settle_s)  # every node up and idle: the bridge at rest, its frames going out
                return measure()
            finally:
                graph.stop()
    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default="models/gravmad_base12", help="relative to the repository root")
    parser.add_argument("--observations", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--burst-hz", type=float, default=120.0)
    parser.add_argument("--burst-ms", type=float, default=0.9)
    parser.add_argument("--processes", type=int, default=4)
    parser.add_argument("--duty", type=float, default=0.1)
    parser.add_argument("--graph-settle-s", type=float, default=45.0, help="wall s for the graph to come up")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(2)
    predictor = KeyposePredictor.from_checkpoint(ROOT / args.checkpoint)
    obs = observations(args.observations, args.seed)
    conditions = [
        ("alone", lambda measure: measure()),
        (f"a thread holding the GIL {args.burst_ms} ms at {args.burst_hz:g} Hz",
         beside_thread(args.burst_hz, args.burst_ms / 1000)),
        (f"{args.processes} processes busy {100 * args.duty:g}% each", beside_processes(args.processes, args.duty)),
        ("beside the idle graph", beside_graph(str(ROOT / args.checkpoint), ROOT / "runs" / "inference_contention.log",
                                               args.graph_settle_s)),
        ("alone again", lambda measure: measure()),
    ]
    time_predictor(predictor, obs, args.repeats)  # warm-up: the first pass ran 2x slower than the last
    rows = []
    for label, condition in conditions:
        ms = condition(lambda: time_predictor(predictor, obs, args.repeats))
        rows.append({"condition": label, "calls": len(ms), "median_ms": float(np.median(ms)),
                     "mean_ms": float(np.mean(ms)), "p95_ms": float(np.percentile(ms, 95))})
        print(rows[-1], flush=True)
    command = (f".venv/bin/python benchmarks/inference_contention.py --observations {args.observations} "
               f"--repeats {args.repeats} --checkpoint {args.checkpoint}")
    report = {"command": command, "machine": cpu_model(), "cpus": os.cpu_count(), "torch_threads": 2, "rows": rows}
    RESULTS.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(RESULTS / "inference_contention.json", json.dumps(report, indent=1).encode())
    lines = ["# Policy inference beside other work", "", f"`{command}`", "",
             f"Machine: {report['machine']}, {report['cpus']} CPUs; 2 torch threads. {args.observations} "
             f"observations x {args.repeats} timed calls of KeyposePredictor.predict (the checkpoint's "
             "sampling steps).",
             "", "| beside | median ms | mean ms | p95 ms |", "|---|---|---|---|"]
    lines += [f"| {r['condition']} | {r['median_ms']:.1f} | {r['mean_ms']:.1f} | {r['p95_ms']:.1f} |" for r in rows]
    atomic_write_bytes(RESULTS / "inference_contention.md", ("\n".join(lines) + "\n").encode())


if __name__ == "__main__":
    main()
