"""The recorder node: every topic of the graph into a bag (an .mcap file, bags.py), as
`ros2 bag record -a -s mcap` records them.

Topics are found as they appear (every discovery_period_s) and read serialized, without
decoding; each subscription matches what its publishers offer (reliable and latched only when
every publisher is), so that latched topics (instruction, context, GravMap) are caught whenever
the recorder starts. Hidden topics (a name part starting with '_', such as actions' feedback
and status) are left out, as `ros2 bag record -a` leaves them. Log times are the node's clock
(/clock's time in simulation, like the graph's stamps). The bag is closed and put in place
when the node shuts down.

Recording never stops the graph: a bag that cannot be written (a read-only folder, a full disk)
is reported once on ~/status, what was written is dropped, the node unsubscribes (it takes no more
messages it cannot write) and keeps running.
"""

from __future__ import annotations

import resource
import sys
import threading
from functools import partial
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .bags import BagError, BagWriter
from .node_main import run_node
from .parameters import check_ranges
from .ros_types import interface_class
from .status import StatusReporter

DISCOVERY_RANGE = (0.05, 60.0)  # s
QUEUE_DEPTH = 1000  # messages a subscription keeps while the writer is busy


def subscription_qos(offered: list[QoSProfile]) -> QoSProfile:
    """A QoS that every offered profile is compatible with and that keeps what they keep."""
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def hidden(topic: str) -> bool:
    return any(part.startswith("_") for part in topic.split("/"))


class RecorderNode(Node):
    """Writes every visible topic's messages into the bag ``output``."""

    def __init__(self, node_name: str = "recorder", **node_kwargs: Any) -> None:
        """``node_kwargs`` go to rclpy's Node (context, parameter_overrides: tests and the policy
        node's per-episode bags use them)."""
        super().__init__(node_name, **node_kwargs)
        self.declare_parameter("output", "", ParameterDescriptor(
            read_only=True, description="the bag to write, FILE.mcap (must not exist)"))
        self.declare_parameter("discovery_period_s", 0.5, ParameterDescriptor(
            read_only=True, description="s between looks for new topics"))
        check = check_ranges([self.get_parameter("discovery_period_s")], {"discovery_period_s": DISCOVERY_RANGE})
        if not check.successful:
            raise ValueError(check.reason)
        output = self.get_parameter("output").value
        if not output:
            raise ValueError("output: the bag to write (FILE.mcap) is required")
        self._report = StatusReporter(self)
        self._lock = threading.Lock()  # a message callback may still run while the node is destroyed
        self._writer: BagWriter | None = None
        self._skipped: set[str] = set()
        self.failure = ""  # why the bag is not (or no longer) being written, once it is not
        try:
            self._writer = BagWriter(output)
        except (BagError, OSError) as e:
            self.failure = f"not recording: {e}"
            self._report(f"error: {self.failure}")
        self._recorded: dict[str, Any] = {}
        self._timer = self.create_timer(self.get_parameter("discovery_period_s").value, self.discover)
        if self._writer is not None:
            self._report(f"recording every topic into {output}")
            self.discover()

    def discover(self) -> None:
        """Subscribe to the topics that appeared since the last look (and have a publisher)."""
        if self._writer is None:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recorded or topic in self._skipped or hidden(topic):
                continue
            offered = [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]
            if not offered:
                continue
            try:
                if len(types) != 1:
                    raise ValueError(f"{len(types)} types on one topic: {types}")
                msg_type = interface_class(types[0])
                with self._lock:
                    if self._writer is None:  # closed meanwhile
                        return
                    self._writer.add_topic(topic, types[0], offered)
            except ValueError as e:
                self._skipped.add(topic)
                self._report(f"error: not recording {topic}: {e}")
                continue
            self._recorded[topic] = self.create_subscription(
                msg_type, topic, partial(self.on_message, topic), subscription_qos(offered), raw=True)

    def on_message(self, topic: str, data: bytes) -> None:
        with self._lock:
            if self._writer is None:
                return
            try:
                self._writer.write(topic, self.get_clock().now().nanoseconds, data)
                return
            except OSError as e:  # a full disk, a folder gone: once, then no more recording
                self._writer.abort()
                self._writer = None
                self.failure = f"recording stopped, the bag is dropped: {e}"
        for subscription in self._recorded.values():  # nothing more to write: no more messages to take
            self.destroy_subscription(subscription)
        self._recorded.clear()
        self._report(f"error: {self.failure}")

    @property
    def counts(self) -> dict[str, int]:
        return dict(self._writer.counts) if self._writer is not None else {}

    def close_bag(self) -> str:
        """Close the bag and put it in place (once; later calls do nothing): what was written, as a
        line ('' when nothing is recorded), starting with 'error:' when the bag is dropped."""
        with self._lock:
            writer, self._writer = self._writer, None
        if writer is None:
            return ""
        try:
            path = writer.close()
        except OSError as e:
            writer.abort()
            return f"error: the bag could not be closed and is dropped: {e}"
        return f"bag {path}: {sum(writer.counts.values())} messages on {len(writer.counts)} topics"

    def destroy_node(self) -> None:
        # Printed, not logged: after Ctrl-C the context is gone, and /rosout with it.
        line = self.close_bag()
        if line.startswith("error:"):
            print(line, file=sys.stderr, flush=True)
        elif line:
            usage = resource.getrusage(resource.RUSAGE_SELF)
            print(f"{line} (recorder CPU {usage.ru_utime + usage.ru_stime:.1f} s)", flush=True)
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    run_node(RecorderNode, args)


if __name__ == "__main__":
    main()
