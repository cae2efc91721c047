"""Load on the running simulated graph: a burst of instructions, concurrent goals, and memory
over many consecutive episodes.

    .venv/bin/python benchmarks/load_graph.py --burst 50 --goals 20 --episodes 200

The graph is `gravmad-bringup --graph sim` (one process per node, the shipped model).
1. Burst: after a task reset, --burst copies of the task's instruction on /task_instruction
   within one second. Each instruction is an episode that either runs or is preempted by the
   next one, and ends with a result on /policy/episode_result: counted by reason, and lost =
   sent - results.
2. Concurrent goals: --goals /run_episode goals sent at once (each resets the task), then
   --goals /execute_keypose goals at once (a reachable keypose). Each goal is accepted or
   rejected; an accepted one ends with a result (its reason counted); lost = no answer to the
   goal, or no result, within --timeout s.
3. Memory: --episodes consecutive /run_episode goals (--max-steps keyposes each, to keep them
   short; every stage still runs each step), the resident memory of every node process after
   the first and every 10th, and its growth from the first to the last.
Writes benchmarks/results/load_graph.{json,md,png} and the nodes' log to runs/load_graph.log.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import sys
import threading
import time
from collections import Counter
from pathlib import Path

from fuzz_graph import Probe, sim_graph_commands, wait_future

from gravmad_core.fileio import atomic_write_bytes

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_mb(pid: int) -> float:
    """Resident memory of a process, MB (from /proc: no extra dependency)."""
    with open(f"/proc/{pid}/statm") as f:
        return int(f.read().split()[1]) * PAGE / 1e6


def reason(message: str) -> str:
    """A result's message without its per-episode numbers, to count reasons."""
    return message.split(" (")[0][:80]


class Results:
    """Every result the policy publishes on ~/episode_result, with its arrival time."""

    def __init__(self, probe: Probe) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from gravmad_interfaces.action import RunEpisode

        self.lock = threading.Lock()
        self.items: list[tuple[float, object]] = []
        # Volatile: the results of this run only, not the one latched before it.
        probe.node.create_subscription(RunEpisode.Result, "/policy/episode_result", self._on,
                                       QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))

    def _on(self, msg) -> None:
        with self.lock:
            self.items.append((time.monotonic(), msg))

    def since(self, t: float) -> list:
        with self.lock:
            return [m for s, m in self.items if s >= t]


def burst(probe: Probe, results: Results, args) -> dict:
    """--burst instructions within a second; every one must end with a result."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from gravmad_interfaces.srv import ResetTask

    reset_client = probe.node.create_client(ResetTask, "/sim_bridge/reset_task")
    reset_client.wait_for_service(timeout_sec=60)
    reset = reset_client.call_async(ResetTask.Request(task=args.task, variation=0, seed=0))
    if not wait_future(reset, 60) or not reset.result().success:
        raise RuntimeError("the task reset failed before the burst")
    # As deep as the burst: a reliable writer that keeps only its last sample (LATCHED) drops those
    # its reader has not acknowledged yet (1 of 50 on 2026-12-24), which would be the sender's loss.
    publisher = probe.node.create_publisher(String, "/task_instruction", QoSProfile(
        depth=args.burst, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    deadline = time.monotonic() + 30
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.1)
    t0 = time.monotonic()
    for _ in range(args.burst):
        publisher.publish(String(data=reset.result().instruction))
        time.sleep(1.0 / args.burst * 0.9)
    sent_s = time.monotonic() - t0
    deadline = t0 + min(args.timeout, 300.0)  # the last instruction's episode runs to its end
    while len(results.since(t0)) < args.burst and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(2.0)  # anything late still counts, anything extra shows
    got = results.since(t0)
    reasons = Counter(reason(r.message) for r in got)
    return {"sent": args.burst, "sent_within_s": round(sent_s, 3), "results": len(got),
            "ran_to_the_end": sum(1 for r in got if "preempted" not in r.message),
            "preempted_with_reason": sum(1 for r in got if "preempted" in r.message),
            "lost": max(0, args.burst - len(got)), "reasons": dict(reasons)}


def concurrent(probe: Probe, cls, name: str, goals: list, timeout: float) -> dict:
    """Send every goal at once; count the answers and the results."""
    from gravmad_nodes.qos import ACTION_QOS_ARGS
    from gravmad_nodes.action_client import ActionClient

    client = ActionClient(probe.node, cls, name, **ACTION_QOS_ARGS)
    probe.action_clients.append(client)
    if not client.wait_for_server(timeout_sec=60):
        raise RuntimeError(f"{name} is not served")
    t0 = time.monotonic()
    sent = [client.send_goal_async(g) for g in goals]
    answered = [wait_future(f, max(0.0, t0 + 60 - time.monotonic())) for f in sent]
    accepted = [f.result() for f, ok in zip(sent, answered) if ok and f.result().accepted]
    done = [h.get_result_async() for h in accepted]
    ended = [wait_future(f, max(0.0, t0 + timeout - time.monotonic())) for f in done]
    reasons = Counter(reason(f.result().result.message) for f, ok in zip(done, ended) if ok)
    return {"sent": len(goals), "answered": sum(answered), "accepted": len(accepted),
            "rejected": sum(1 for f, ok in zip(sent, answered) if ok and not f.result().accepted),
            "results": sum(ended), "lost": (len(goals) - sum(answered)) + (len(accepted) - sum(ended)),
            "reasons": dict(reasons), "seconds": round(time.monotonic() - t0, 1)}


def memory(probe: Probe, procs: dict, args) -> dict:
    """RSS of every node after the first and every 10th of --episodes consecutive episodes."""
    from gravmad_interfaces.action import RunEpisode

    from gravmad_nodes.qos import ACTION_QOS_ARGS
    from gravmad_nodes.action_client import ActionClient
    from tqdm import tqdm

    client = ActionClient(probe.node, RunEpisode, "run_episode", **ACTION_QOS_ARGS)
    probe.action_clients.append(client)
    client.wait_for_server(timeout_sec=60)
    samples: list[dict] = []
    outcomes: Counter = Counter()
    for i in tqdm(range(1, args.episodes + 1), desc="episodes", unit="ep"):
        goal = RunEpisode.Goal(task=args.task, variation=i % 3, seed=i, max_steps=args.max_steps)
        sent = client.send_goal_async(goal)
        if not wait_future(sent, 60) or not sent.result().accepted:
            outcomes["goal not accepted"] += 1
            continue
        done = sent.result().get_result_async()
        if not wait_future(done, args.timeout):
            outcomes[f"no result within {args.timeout:.0f} s"] += 1
            continue
        outcomes[reason(done.result().result.message)] += 1
        if i == 1 or i % 10 == 0:
            samples.append({"episode": i, **{n: round(rss_mb(p.pid), 1) for n, p in procs.items()}})
    first, last = samples[0], samples[-1]
    growth = {n: round(100 * (last[n] - first[n]) / first[n], 1) for n in procs}
    return {"episodes": args.episodes, "max_steps": args.max_steps, "outcomes": dict(outcomes), "rss_mb": samples,
            "growth_pct": growth}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", default=str(ROOT / "models" / "gravmad_base12"))
    parser.add_argument("--task", default="push_button_light")
    parser.add_argument("--burst", type=int, default=50, help="instructions within one second")
    parser.add_argument("--goals", type=int, default=20, help="concurrent goals per action")
    parser.add_argument("--episodes", type=int, default=200, help="consecutive episodes for the memory figure")
    parser.add_argument("--max-steps", type=int, default=2, help="keyposes per episode of the memory run")
    parser.add_argument("--timeout", type=float, default=600.0, help="s for every result of a phase")
    parser.add_argument("--out", default=str(RESULTS / "load_graph"))
    args = parser.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 101)))

    from gravmad_interfaces.action import ExecuteKeypose, RunEpisode
    from gravmad_nodes.bringup import Bringup

    nodes, commands = sim_graph_commands(args.checkpoint)
    (ROOT / "runs").mkdir(exist_ok=True)
    log = ROOT / "runs" / "load_graph.log"
    report: dict = {"command": "benchmarks/load_graph.py " + " ".join(argv if argv is not None else sys.argv[1:]),
                    "machine": f"{platform.machine()}, {os.cpu_count()} CPUs", "task": args.task}
    with open(log, "w") as out:
        graph = Bringup(commands, shutdown_timeout=20.0, out=out)
        graph.start()
        probe = Probe(nodes)
        try:
            results = Results(probe)
            if not probe.action_client(RunEpisode, "run_episode").wait_for_server(timeout_sec=300):
                raise RuntimeError(f"the graph did not come up (log: {log})")
            report["burst"] = burst(probe, results, args)
            print("burst:", json.dumps(report["burst"]), flush=True)
            goals = [RunEpisode.Goal(task=args.task, variation=0, seed=i) for i in range(args.goals)]
            report["run_episode_goals"] = concurrent(probe, RunEpisode, "run_episode", goals, args.timeout)
            print("run_episode:", json.dumps(report["run_episode_goals"]), flush=True)
            keypose = ExecuteKeypose.Goal()
            keypose.target.pose.position.x, keypose.target.pose.position.z = 0.45, 0.3
            keypose.target.pose.orientation.x, keypose.target.pose.orientation.w = 1.0, 0.0  # pointing down
            keypose.target.gripper_open = 1.0
            report["execute_keypose_goals"] = concurrent(probe, ExecuteKeypose, "execute_keypose",
                                                         [keypose] * args.goals, args.timeout)
            print("execute_keypose:", json.dumps(report["execute_keypose_goals"]), flush=True)
            report["memory"] = memory(probe, graph.procs, args)
            print("memory:", json.dumps(report["memory"]["growth_pct"]), flush=True)
            report["crashed"] = [n for n, p in graph.procs.items() if p.poll() is not None]
        finally:
            graph.stop()  # first: a probe that hangs on closing must not leave the nodes running
            probe.close()
    write(report, Path(args.out))


def write(report: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out.with_suffix(".json"), json.dumps(report, indent=1).encode())
    lines = ["# Load on the running graph", "", f"`.venv/bin/python {report['command']}` on {report['machine']}, "
             f"task {report['task']}.", "",
             "| load | sent | answered | accepted | rejected | results | ran to the end | preempted | lost | reasons |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    b = report["burst"]
    lines.append(f"| {b['sent']} instructions in {b['sent_within_s']} s on /task_instruction | {b['sent']} | | | | "
                 f"{b['results']} | {b['ran_to_the_end']} | {b['preempted_with_reason']} | {b['lost']} | "
                 + "; ".join(f"{k}: {v}" for k, v in b["reasons"].items()) + " |")
    for key, label in (("run_episode_goals", "/run_episode"), ("execute_keypose_goals", "/execute_keypose")):
        g = report[key]
        lines.append(f"| {g['sent']} concurrent goals on {label} | {g['sent']} | {g['answered']} | {g['accepted']} | "
                     f"{g['rejected']} | {g['results']} | | | {g['lost']} | "
                     + "; ".join(f"{k}: {v}" for k, v in g["reasons"].items()) + " |")
    m = report["memory"]
    first, last = m["rss_mb"][0], m["rss_mb"][-1]
    lines += ["", f"Memory over {m['episodes']} consecutive episodes ({m['max_steps']} keyposes each; outcomes: "
              + "; ".join(f"{k}: {v}" for k, v in m["outcomes"].items()) + "). Nodes that died: "
              f"{', '.join(report['crashed']) or 'none'}.", "",
              f"| node | RSS after episode {first['episode']}, MB | after episode {last['episode']}, MB | growth % |",
              "|---|---|---|---|"]
    lines += [f"| {n} | {first[n]} | {last[n]} | {g} |" for n, g in m["growth_pct"].items()]
    lines += ["", f"![RSS per node over the episodes]({out.with_suffix('.png').name})"]
    atomic_write_bytes(out.with_suffix(".md"), ("\n".join(lines) + "\n").encode())
    fig, ax = plt.subplots(figsize=(7, 4))
    for n in m["growth_pct"]:
        ax.plot([s["episode"] for s in m["rss_mb"]], [s[n] for s in m["rss_mb"]], marker=".", label=n)
    ax.set_xlabel("consecutive episodes")
    ax.set_ylabel("resident memory, MB")
    ax.set_title("Node memory over consecutive episodes")
    ax.legend(fontsize=8)
    fig.tight_layout()
    tmp = out.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    os.replace(tmp, out.with_suffix(".png"))


if __name__ == "__main__":
    main()
