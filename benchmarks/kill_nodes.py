"""SIGKILL each node of the running simulated graph in turn, mid-episode, at the stage it
serves: what the episode reported, how long it took to end, whether the arm held still, and
whether the next episode ran to the end after the node was restarted.

    .venv/bin/python benchmarks/kill_nodes.py --task push_button_light

The graph is `gravmad-bringup --graph sim`'s, one process per node, the shipped model. Each
round sends a `run_episode` goal, kills the victim as the episode's feedback enters the
victim's stage (detector: detect, planner: plan, GravMap: gravmap, policy: policy, executor and
sim bridge: execute), waits for the episode to end (the policy node's own death ends it for
the client when the action server goes away), checks the arm for 2 s, restarts the victim,
and runs the next episode. Writes benchmarks/results/kill_nodes.{json,md}.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import subprocess
import threading
import time
from pathlib import Path

import numpy as np

from gravmad_core.fileio import atomic_write_bytes

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
STAGE_OF = {"detector": "detect", "planner": "plan", "gravmap": "gravmap", "policy": "policy",
            "executor": "execute", "sim_bridge": "execute"}
STILL_RAD = 0.005


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", default=str(ROOT / "models" / "gravmad_base12"))
    parser.add_argument("--task", default="push_button_light")
    parser.add_argument("--variation", type=int, default=0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episode-timeout", type=float, default=300.0, help="s to wait for an episode's end")
    parser.add_argument("--victims", default=",".join(STAGE_OF))
    parser.add_argument("--out", default=str(RESULTS / "kill_nodes"))
    args = parser.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 101)))

    import rclpy
    from gravmad_nodes.action_client import ActionClient
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from gravmad_core.motion import panda
    from gravmad_interfaces.action import RunEpisode
    from gravmad_nodes.bringup import GRAPHS, node_command, sim_time_params
    from gravmad_nodes.conversions import joint_arrays
    from gravmad_nodes.node_main import stop_executor

    nodes = GRAPHS["sim"]
    checkpoint = str(Path(args.checkpoint).resolve())
    params = {"policy": [f"checkpoint:={checkpoint}"], "gravmap": [f"checkpoint:={checkpoint}"]}
    logs = ROOT / "runs" / "kill_nodes"
    logs.mkdir(parents=True, exist_ok=True)
    procs: dict[str, subprocess.Popen] = {}

    def start(name: str) -> None:
        with open(logs / f"{name}.log", "ab") as out:
            procs[name] = subprocess.Popen(node_command(name, None, [*sim_time_params(name, nodes), *params.get(name, [])]),
                                           stdout=out, stderr=subprocess.STDOUT)

    for name in nodes:
        start(name)
    rclpy.init()
    node = rclpy.create_node("kill_nodes")
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    lock = threading.Lock()
    joints: list[np.ndarray] = []
    ready: dict[str, float] = {}
    status_qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

    def on_joints(msg) -> None:
        try:
            q = joint_arrays(msg, panda.ARM_JOINT_NAMES)[0]
        except ValueError:
            return
        with lock:
            joints.append(q)

    def on_status(msg, name: str) -> None:
        if msg.data.startswith("ready"):
            ready[name] = time.monotonic()

    node.create_subscription(JointState, "/joint_states", on_joints, 50)
    for n in nodes:
        node.create_subscription(String, f"/{n}/status", lambda m, n=n: on_status(m, n), status_qos)
    action = ActionClient(node, RunEpisode, "run_episode")
    threading.Thread(target=executor.spin, daemon=True).start()

    def wait(condition, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            time.sleep(0.02)
        return False

    def episode(kill: str | None) -> dict:
        """One episode; with ``kill``, that node is killed as the episode enters its stage."""
        stages: list[str] = []
        goal = RunEpisode.Goal(task=args.task, variation=args.variation, seed=args.seed)
        sent = action.send_goal_async(goal, feedback_callback=lambda f: stages.append(f.feedback.stage))
        if not wait(sent.done, 60) or not sent.result().accepted:
            return {"result": "goal not accepted"}
        done = sent.result().get_result_async()
        row: dict = {}
        if kill is not None:
            if not wait(lambda: STAGE_OF[kill] in stages or done.done(), args.episode_timeout):
                return {"result": f"never reached the {STAGE_OF[kill]} stage"}
            if done.done():
                return {"result": f"ended before the {STAGE_OF[kill]} stage: {done.result().result.message}"}
            procs[kill].kill()
            procs[kill].wait()
            row["killed_at"] = time.monotonic()
        ended = wait(lambda: done.done() or (kill == "policy" and not action.server_is_ready()), args.episode_timeout)
        t_end = time.monotonic()
        if not ended:
            row["result"] = f"no end within {args.episode_timeout:.0f} s"
        elif done.done():
            r = done.result().result
            row["result"] = f"{'success' if r.success else 'failed'}: {r.message} ({r.steps} steps)"
            row["success"] = bool(r.success)
        else:
            row["result"] = "the run_episode server went away with its node (the client sees it gone)"
        if "killed_at" in row:
            row["end_s"] = t_end - row.pop("killed_at")
        with lock:
            q0 = joints[-1].copy() if joints else None
        time.sleep(2.0)
        with lock:
            row["arm_motion_rad"] = float(np.max(np.abs(joints[-1] - q0))) if q0 is not None else None
        return row

    rows = {}
    try:
        if not wait(lambda: action.server_is_ready() and joints and len(ready) == len(nodes), 300):
            raise RuntimeError(f"the graph did not come up (logs: {logs})")
        rows["(none)"] = {"during": episode(None)}
        print("baseline:", rows["(none)"], flush=True)
        for victim in args.victims.split(","):
            during = episode(victim)
            ready.pop(victim, None)
            t0 = time.monotonic()
            start(victim)
            up = wait(lambda: victim in ready and action.server_is_ready(), 300)
            after = episode(None) if up else {"result": "the restarted node did not report ready"}
            others = [n for n, p in procs.items() if n != victim and p.poll() is not None]
            rows[victim] = {"stage": STAGE_OF[victim], "during": during, "restart_s": time.monotonic() - t0,
                            "after": after, "other_nodes_died": others}
            print(f"{victim}: {json.dumps(rows[victim])}", flush=True)
    finally:
        for p in procs.values():  # first: a client that hangs on closing must not leave the nodes running
            if p.poll() is None:
                p.kill()
                p.wait()
        stop_executor(executor)
        action.destroy()
        node.destroy_node()
        rclpy.try_shutdown()
    report = {"command": f"benchmarks/kill_nodes.py --task {args.task} --variation {args.variation} --seed {args.seed}",
              "machine": f"{platform.machine()}, {os.cpu_count()} CPUs", "rounds": rows}
    write(report, Path(args.out))


def write(report: dict, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out.with_suffix(".json"), json.dumps(report, indent=1).encode())
    lines = ["# Each node killed mid-episode", "", f"`.venv/bin/python {report['command']}` on {report['machine']}.", "",
             "| node killed | at stage | what the episode reported | s from kill to the end | arm motion after, rad | "
             "restart s | next episode | other nodes died |", "|---|---|---|---|---|---|---|---|"]
    for victim, r in report["rounds"].items():
        d = r["during"]
        motion = d.get("arm_motion_rad")
        lines.append(f"| {victim} | {r.get('stage', '')} | {d['result']} | "
                     f"{format(d['end_s'], '.1f') if 'end_s' in d else ''} | "
                     f"{'' if motion is None else format(motion, '.4f')} | "
                     f"{format(r['restart_s'], '.0f') if 'restart_s' in r else ''} | "
                     f"{r['after']['result'] if 'after' in r else ''} | {', '.join(r.get('other_nodes_died', [])) or 0} |")
    atomic_write_bytes(out.with_suffix(".md"), ("\n".join(lines) + "\n").encode())


if __name__ == "__main__":
    main()
