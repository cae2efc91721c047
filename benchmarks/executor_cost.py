"""What one rclpy executor costs a node that only listens: the CPU of a subscriber process per
executor kind, fed /clock and one 256x256 camera (colour, depth, camera_info, pose) at 20 Hz,
what every node of the simulated graph receives at rest.

    .venv/bin/python benchmarks/executor_cost.py [--seconds 10]

Kinds: `mt_spin_once` (rclpy's MultiThreadedExecutor(3) spun by spin_once(0.1) in a loop, as
gravmad_nodes.node_main.run_node spins the nodes), `mt_spin` (the same executor's own spin()),
`bounded_spin_once` (node_main.BoundedMultiThreadedExecutor(3), which the nodes spin, the same
way), `bounded_own_groups` (the same, each subscription in a callback group of its own, as the
nodes' inputs), `single` (SingleThreadedExecutor.spin()), `events`
(rclpy.experimental.EventsExecutor.spin()). Every kind but `bounded_own_groups` has its five
subscriptions in one mutually exclusive group. Each subscriber is its own process; its callbacks
count the messages and, for an image, convert its data to float32 and sum it (a node decodes
each frame); the CPU is the process's user + system time over the window. Writes
benchmarks/results/executor_cost.{json,md}.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import resource
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from gravmad_core.fileio import atomic_write_bytes
from machine import cpu_model

RESULTS = Path(__file__).resolve().parent / "results"
KINDS = ("mt_spin_once", "mt_spin", "bounded_spin_once", "bounded_own_groups", "single", "events")
RATE_HZ = 20.0
SIZE = 256


def publish() -> None:
    """The bridge's traffic at rest: per tick /clock and the four parts of a frame."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import CameraInfo, Image

    rclpy.init()
    node = rclpy.create_node("executor_cost_publisher")
    clock = node.create_publisher(Clock, "/clock", 10)
    parts = [(node.create_publisher(Image, "/bench/rgb", qos_profile_sensor_data),
              Image(height=SIZE, width=SIZE, encoding="rgb8", step=3 * SIZE, data=bytes(3 * SIZE * SIZE))),
             (node.create_publisher(Image, "/bench/depth", qos_profile_sensor_data),
              Image(height=SIZE, width=SIZE, encoding="16UC1", step=2 * SIZE, data=bytes(2 * SIZE * SIZE))),
             (node.create_publisher(CameraInfo, "/bench/info", qos_profile_sensor_data), CameraInfo()),
             (node.create_publisher(PoseStamped, "/bench/pose", qos_profile_sensor_data), PoseStamped())]

    def tick() -> None:
        stamp = node.get_clock().now().to_msg()
        clock.publish(Clock(clock=stamp))
        for pub, msg in parts:
            msg.header.stamp = stamp
            pub.publish(msg)

    node.create_timer(1.0 / RATE_HZ, tick)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):  # terminated by the run
        pass


def subscribe(kind: str, seconds: float) -> None:
    """One subscriber with executor ``kind``; prints its measurement as JSON."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import CameraInfo, Image

    from gravmad_nodes.node_main import BoundedMultiThreadedExecutor

    rclpy.init()
    node = rclpy.create_node("executor_cost_subscriber")
    shared = MutuallyExclusiveCallbackGroup()
    received = [0]

    def count(msg: object) -> None:
        received[0] += 1
        if isinstance(msg, Image):
            np.frombuffer(msg.data, dtype=np.uint8).astype(np.float32).sum()

    def group() -> MutuallyExclusiveCallbackGroup:
        return MutuallyExclusiveCallbackGroup() if kind == "bounded_own_groups" else shared

    node.create_subscription(Clock, "/clock", count, 10, callback_group=group())
    for topic, msg_type in (("rgb", Image), ("depth", Image), ("info", CameraInfo), ("pose", PoseStamped)):
        node.create_subscription(msg_type, f"/bench/{topic}", count, qos_profile_sensor_data, callback_group=group())
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        executor = EventsExecutor()
    elif kind.startswith("mt"):
        executor = MultiThreadedExecutor(num_threads=3)
    elif kind.startswith("bounded"):
        executor = BoundedMultiThreadedExecutor(num_threads=3)
    else:
        executor = SingleThreadedExecutor()
    executor.add_node(node)

    def spin() -> None:
        if kind.endswith("_spin_once") or kind == "bounded_own_groups":
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        else:
            executor.spin()

    threading.Thread(target=spin, daemon=True).start()
    time.sleep(3.0)  # discovery
    r0, n0, t0 = resource.getrusage(resource.RUSAGE_SELF), received[0], time.monotonic()
    time.sleep(seconds)
    r1, dt = resource.getrusage(resource.RUSAGE_SELF), time.monotonic() - t0
    cpu = (r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime) / dt
    print(json.dumps({"kind": kind, "cores": round(cpu, 3), "messages_per_s": round((received[0] - n0) / dt, 1)}),
          flush=True)
    os._exit(0)  # an executor spinning on a daemon thread: no clean shutdown to measure


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--role", choices=("run", "publish", *KINDS), default="run", help=argparse.SUPPRESS)
    parser.add_argument("--out", default=str(RESULTS / "executor_cost"))
    args = parser.parse_args()
    if args.role == "publish":
        return publish()
    if args.role != "run":
        return subscribe(args.role, args.seconds)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(random.randint(1, 200)))
    me = [sys.executable, __file__, "--seconds", str(args.seconds)]
    publisher = subprocess.Popen([*me, "--role", "publish"], env=env)
    rows = []
    try:
        time.sleep(2.0)
        for kind in KINDS:
            out = subprocess.run([*me, "--role", kind], env=env, capture_output=True, text=True,
                                 timeout=args.seconds + 60)
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
            print(rows[-1], flush=True)
    finally:
        publisher.terminate()
        publisher.wait(10)
    expected = 5 * RATE_HZ
    result = {"machine": f"{cpu_model()}, {os.cpu_count()} CPUs, Python {platform.python_version()}",
              "argv": sys.argv[1:], "rate_hz": RATE_HZ, "messages_sent_per_s": expected, "rows": rows}
    out = Path(args.out)
    atomic_write_bytes(out.with_suffix(".json"), (json.dumps(result, indent=2) + "\n").encode())
    lines = ["# What an rclpy executor costs a node that only listens", "",
             "`.venv/bin/python benchmarks/executor_cost.py " + " ".join(sys.argv[1:]) + "`", "",
             f"Machine: {result['machine']}. One subscriber process per executor, fed /clock and a {SIZE}x{SIZE} "
             f"camera (colour, depth, camera_info, pose) at {RATE_HZ:g} Hz ({expected:g} messages/s), the "
             "callbacks counting and summing each image as float32 (the kinds: the script's docstring). CPU = the "
             "process's user + system time over the window.", "",
             "| executor | cores | messages/s received |", "|---|---|---|"]
    lines += [f"| {r['kind']} | {r['cores']:.3f} | {r['messages_per_s']:g} |" for r in rows]
    atomic_write_bytes(out.with_suffix(".md"), ("\n".join(lines) + "\n").encode())


if __name__ == "__main__":
    main()
