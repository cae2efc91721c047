"""The status topic every node has: human-readable lines on ~/status, latched, and in the log."""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

# Instruction and status topics: a late joiner gets the last value (notes/ros_wheels.md).
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
REPEAT_S = 5.0  # the same input error goes out at most this often: a bad stream arrives at camera rate
# The bridge and the executor end every status line with their count of commands refused for the
# Panda's joint, velocity or workspace limits since they started.
LIMIT_REFUSALS_RE = re.compile(r"\[limit refusals: (\d+)\]$")


def limit_refusals_text(count: int) -> str:
    """The status lines' tail that LIMIT_REFUSALS_RE reads back."""
    return f"[limit refusals: {count}]"


class StatusReporter:
    """Publishes on ``~/status``; lines starting with "error" are logged as errors. ``suffix``,
    when given, is appended to every line (after throttling, which compares the text alone)."""

    def __init__(self, node: Node, suffix: Callable[[], str] | None = None) -> None:
        self._node = node
        self._suffix = suffix
        self._pub = node.create_publisher(String, "~/status", LATCHED)
        self._lock = threading.Lock()
        self._last: dict[str, float] = {}

    def __call__(self, text: str, throttle: bool = False) -> None:
        if throttle:
            now = time.monotonic()
            with self._lock:
                if now - self._last.get(text, -REPEAT_S) < REPEAT_S:
                    return
                self._last[text] = now
        if self._suffix is not None:
            text = f"{text} {self._suffix()}"
        # rclpy's logger fixes one severity per call site: two calls, not one chosen call.
        if text.startswith("error"):
            self._node.get_logger().error(text)
        else:
            self._node.get_logger().info(text)
        self._pub.publish(String(data=text))
