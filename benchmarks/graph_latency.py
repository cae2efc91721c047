"""Episodes through the ROS 2 graph against the same episodes in-process: per-stage latency and
success, with the same checkpoint, tasks, variations and seeds.

    .venv/bin/python benchmarks/graph_latency.py --episodes 13                       # the bridge on demand
    .venv/bin/python benchmarks/graph_latency.py --episodes 2 --real-time-factor 1   # as a real arm moves

In-process is `gravmad-sim eval`'s loop (sim_bridge.evaluation.run_episode), its stages timed by
wrapping the port calls it makes; the graph is `gravmad-bringup --graph sim` (one process per
node) driven by run_episode goals. Both run the core's episode loop (gravmad_core.episode), which
seeds the policy with the episode's seed, so both sample from the same generator state.
Episode seeds follow `gravmad-sim eval`: 10_000 + i, variation i mod the task's count.

Stages: reset (the task's scene made), detect, plan, observe (each step's camera frame and joint
state: in-process the render, in the graph the wait for a fresh frame), gravmap (in-process: the
GravMap the policy builds inside its stage, as in training; graph: the GravMap node's call, made in
addition to publish the map, while the policy infers: the wait for its answer before the arm
moves), policy (inference), motion_planning and motion (in-process: the core planner's call and the
rest of the motion port's call, physics and the gripper; graph: the executor's planning and
execution times), check, and other: the rest of the episode's time (in the graph the round trips
of the actions and services around the stages). Writes benchmarks/results/graph_latency.{json,md}
and the nodes' log to runs/graph_latency.log.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import statistics
import sys
import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from gravmad_core.fileio import atomic_write_bytes
from machine import cpu_model
from sim_bridge.tasks import CORE_TASKS

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
STAGES = ("reset", "detect", "plan", "observe", "gravmap", "policy", "motion_planning", "motion", "check", "other")


def jobs(tasks: list[str], episodes: int) -> list[tuple[str, int, int]]:
    from sim_bridge.tasks import task_class

    return [(t, i % task_class(t).variation_count, 10_000 + i) for t in tasks for i in range(episodes)]


@contextmanager
def timed_calls(targets: dict[str, list[tuple[object, str]]], clock: dict[str, float]) -> Iterator[None]:
    """Wrap each (owner, attribute) so that its wall time adds to clock[stage]; restored on exit."""
    saved = []
    for stage, pairs in targets.items():
        for owner, name in pairs:
            original = getattr(owner, name)

            def wrapper(*args, _original=original, _stage=stage, **kwargs):
                t0 = time.perf_counter()
                try:
                    return _original(*args, **kwargs)
                finally:
                    clock[_stage] += time.perf_counter() - t0

            saved.append((owner, name, original, name in vars(owner)))
            setattr(owner, name, wrapper)
    try:
        yield
    finally:
        for owner, name, original, own in reversed(saved):
            if own:
                setattr(owner, name, original)
            else:  # inherited: drop the wrapper, the base class's method shows through again
                delattr(owner, name)


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a process so far (all its threads), from /proc (Linux)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def in_process(checkpoint: str, job_list: list[tuple[str, int, int]], sampling_steps: int | None) -> list[dict]:
    from gravmad_core.foundation.planner import OfflinePlanner
    from gravmad_core.gravmap import GravMapGenerator
    from gravmad_core.model.inference import KeyposePredictor
    from gravmad_core.motion.keypose import KeyposePlanner
    from sim_bridge import evaluation
    from sim_bridge.expert import ExpertRunner
    from sim_bridge.world.world import World

    predictor = KeyposePredictor.from_checkpoint(checkpoint, sampling_steps)
    world, runner = World(("front",)), ExpertRunner()
    rows = []
    cpu0 = time.process_time()
    try:
        for task, variation, seed in job_list:
            clock: dict[str, float] = defaultdict(float)
            targets = {"reset": [(evaluation, "make_task")],
                       "detect": [(evaluation.SimPorts, "detect")], "plan": [(OfflinePlanner, "plan")],
                       "observe": [(evaluation.SimPorts, "observe")],
                       "gravmap": [(GravMapGenerator, "prepare"), (GravMapGenerator, "generate")],
                       "motion_planning": [(KeyposePlanner, "plan"), (KeyposePlanner, "follow_path")],
                       "motion": [(evaluation.SimPorts, "execute")], "check": [(evaluation.SimPorts, "succeeded")]}
            with timed_calls(targets, clock):
                r = evaluation.run_episode(predictor, world, runner, task, variation, seed)
            clock["policy"] = sum(r.keypose_ms) / 1000.0
            clock["motion"] -= clock["motion_planning"]  # the port's call holds the planner's
            # The GravMap is built inside the policy's stage here: not counted twice.
            clock["other"] = r.episode_s - sum(v for k, v in clock.items() if k != "gravmap")
            rows.append({"task": task, "variation": variation, "seed": seed, "success": r.success, "steps": r.steps,
                         "reason": r.reason, "episode_s": r.episode_s, "stages": dict(clock)})
            print(f"in-process {task} v{variation} s{seed}: {r.reason} ({r.steps} steps, {r.episode_s:.1f} s)")
    finally:
        world.close()
        runner.close()
    return rows, {"in-process": time.process_time() - cpu0}


def through_graph(checkpoint: str, job_list: list[tuple[str, int, int]], sampling_steps: int | None,
                  real_time_factor: float, scene_source: str, log: Path) -> list[dict]:
    import rclpy
    from gravmad_nodes.action_client import ActionClient
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from gravmad_interfaces.action import RunEpisode
    from gravmad_interfaces.srv import Detect, MakeGravMap, Plan, ResetTask
    from gravmad_nodes.bringup import GRAPHS, Bringup, node_command, sim_time_params

    params = {"policy": [f"checkpoint:={checkpoint}", "seed:=0"], "gravmap": [f"checkpoint:={checkpoint}"]}
    if sampling_steps:
        params["policy"].append(f"sampling_steps:={sampling_steps}")
    # 32FC1: the policy sees the depth the in-process loop renders, not millimetres.
    params["sim_bridge"] = ["depth_encoding:=32FC1", f"real_time_factor:={real_time_factor}"]
    params["executor"] = [f"scene_source:={scene_source}"]
    commands = {n: node_command(n, None, [*sim_time_params(n, GRAPHS["sim"]), *params.get(n, [])])
                for n in GRAPHS["sim"]}
    rows = []
    with open(log, "w") as out:
        graph = Bringup(commands, shutdown_timeout=20.0, out=out)
        graph.start()
        context = Context()
        rclpy.init(context=context)
        node = rclpy.create_node("graph_latency", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        client = ActionClient(node, RunEpisode, "run_episode")
        try:
            for srv_type, name in ((Detect, "detect"), (Plan, "plan"), (MakeGravMap, "make_gravmap"),
                                   (ResetTask, "/sim_bridge/reset_task")):
                if not node.create_client(srv_type, name).wait_for_service(timeout_sec=300):
                    raise RuntimeError(f"the graph did not come up: no {name} (log: {log})")
            if not client.wait_for_server(timeout_sec=300):
                raise RuntimeError(f"the graph did not come up: no run_episode (log: {log})")
            cpu0 = {name: cpu_seconds(proc.pid) for name, proc in graph.procs.items()}
            own0 = time.process_time()
            for task, variation, seed in job_list:
                t0 = time.perf_counter()
                future = client.send_goal_async(RunEpisode.Goal(task=task, variation=variation, seed=seed))
                executor.spin_until_future_complete(future, timeout_sec=60)
                result_future = future.result().get_result_async()
                executor.spin_until_future_complete(result_future, timeout_sec=1800)
                r = result_future.result().result
                stages = defaultdict(float)
                for t in r.timings:
                    stages[t.stage] += t.seconds
                stages["motion"] = stages.pop("execution", 0.0)
                stages["gravmap"] += stages.pop("gravmap_wait", 0.0)
                stages["other"] = r.duration_s - sum(stages.values())
                rows.append({"task": task, "variation": variation, "seed": seed, "success": r.success, "steps": r.steps,
                             "reason": r.message, "episode_s": r.duration_s, "client_s": time.perf_counter() - t0,
                             "stages": dict(stages)})
                print(f"graph      {task} v{variation} s{seed}: {r.message} ({r.steps} steps, {r.duration_s:.1f} s)")
            cpu = {name: cpu_seconds(proc.pid) - cpu0[name] for name, proc in graph.procs.items()}
            cpu["client"] = time.process_time() - own0
        finally:
            client.destroy()
            node.destroy_node()
            rclpy.try_shutdown(context=context)
            graph.stop()
    return rows, cpu


def summary(rows: list[dict]) -> dict:
    out = {"success": float(np.mean([r["success"] for r in rows])),
           "episode_s_median": statistics.median(r["episode_s"] for r in rows),
           "episode_s_total": sum(r["episode_s"] for r in rows)}
    for stage in STAGES:
        out[f"{stage}_s_median"] = statistics.median(r["stages"].get(stage, 0.0) for r in rows)
    return out


def pace(real_time_factor: float) -> str:
    return "on demand (real_time_factor 0)" if real_time_factor == 0 else f"at {real_time_factor}x real time"


def write(result: dict, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out.with_suffix(".json"), json.dumps(result, indent=1).encode())
    a, b = result["in_process"]["summary"], result["graph"]["summary"]
    lines = [f"# Graph vs in-process ({result['episodes']} episodes, checkpoint `{result['checkpoint']}`)", "",
             f"`.venv/bin/python benchmarks/graph_latency.py {' '.join(result['argv'])}`", "",
             f"Machine: {result['machine']}. Sim bridge {pace(result['real_time_factor'])} (in-process "
             f"physics is not paced); executor obstacles: {result['scene_source']}. Median seconds per episode; "
             "success over all episodes.", "",
             "| | in-process | graph | graph / in-process |", "|---|---|---|---|"]
    for key in ("success", "episode_s_median", *[f"{s}_s_median" for s in STAGES]):
        ratio = f"{b[key] / a[key]:.2f}" if a[key] and key != "success" else ""
        lines.append(f"| {key} | {a[key]:.3f} | {b[key]:.3f} | {ratio} |")
    pairs = list(zip(result["in_process"]["episodes"], result["graph"]["episodes"]))
    same = sum(x["success"] == y["success"] for x, y in pairs)
    lines += ["", f"Successes: {sum(x['success'] for x, _ in pairs)} in-process, {sum(y['success'] for _, y in pairs)} "
              f"through the graph, of {len(pairs)}; the same outcome in {same}.",
              "", f"Graph overhead on the total episode time: {result['graph_overhead']:+.1%} (target <= +20%).", "",
              "CPU seconds over all the episodes, per process (user + system, all threads; wall: the episodes' "
              "total):", "", "| process | CPU s |", "|---|---|",
              *[f"| {name} | {seconds:.1f} |" for name, seconds in
                (*result["in_process"]["cpu_s"].items(), *result["graph"]["cpu_s"].items())],
              f"| wall, in-process | {a['episode_s_total']:.1f} |", f"| wall, graph | {b['episode_s_total']:.1f} |", "",
              "| task | variation | seed | in-process | graph |", "|---|---|---|---|---|"]
    for x, y in zip(result["in_process"]["episodes"], result["graph"]["episodes"]):
        lines.append(f"| {x['task']} | {x['variation']} | {x['seed']} | {x['reason']} ({x['episode_s']:.1f} s) | "
                     f"{y['reason']} ({y['episode_s']:.1f} s) |")
    atomic_write_bytes(out.with_suffix(".md"), ("\n".join(lines) + "\n").encode())


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", default="models/gravmad_base12", help="relative to the repository root")
    parser.add_argument("--tasks", default=",".join(CORE_TASKS))
    parser.add_argument("--episodes", type=int, default=10, help="per task")
    parser.add_argument("--sampling-steps", type=int, default=0, help="0 = the checkpoint's")
    parser.add_argument("--real-time-factor", type=float, default=0.0,
                        help="the sim bridge's speed: in-process physics is not paced by the wall clock, the "
                             "bridge's is (1.0 = as a real arm moves; 0 = as fast as the graph consumes it)")
    parser.add_argument("--scene-source", default="ground_truth", choices=("none", "pointcloud", "ground_truth"),
                        help="the executor's obstacles; ground_truth is what the in-process loop plans with")
    parser.add_argument("--out", default=str(RESULTS / "graph_latency"))
    args = parser.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 101)))
    checkpoint = str(ROOT / args.checkpoint)
    job_list = jobs(args.tasks.split(","), args.episodes)
    steps = args.sampling_steps or None
    local, local_cpu = in_process(checkpoint, job_list, steps)
    (ROOT / "runs").mkdir(exist_ok=True)  # the nodes' log: git-ignored, the results file names it
    graph, graph_cpu = through_graph(checkpoint, job_list, steps, args.real_time_factor, args.scene_source,
                          ROOT / "runs" / "graph_latency.log")
    result = {"checkpoint": args.checkpoint, "episodes": len(job_list), "real_time_factor": args.real_time_factor,
              "scene_source": args.scene_source,
              "machine": f"{cpu_model()}, {os.cpu_count()} CPUs, Python {platform.python_version()}",
              "argv": sys.argv[1:],
              "in_process": {"summary": summary(local), "cpu_s": local_cpu, "episodes": local},
              "graph": {"summary": summary(graph), "cpu_s": graph_cpu, "episodes": graph}}
    result["graph_overhead"] = result["graph"]["summary"]["episode_s_total"] / \
        result["in_process"]["summary"]["episode_s_total"] - 1.0
    write(result, Path(args.out))
    print(Path(args.out).with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
