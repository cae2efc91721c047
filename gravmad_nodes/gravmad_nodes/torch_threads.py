"""How many threads a node's torch work takes: by default one core fewer than torch would take, so
that the rest of the graph keeps a core.

The policy's inference on torch's default two threads (two cores) ran 1.5 to 2.5 times its
in-process time beside the graph: each parallel operation waits for both threads, and the other
nodes' callbacks (the bridge's physics and renders, every /clock) keep taking one of the cores.
With one thread for the policy node, 16-episode runs alternated with the default took 10% less
time in all (5 of 6 pairs faster; benchmarks/results/graph_latency_history.md)."""

from __future__ import annotations

import torch
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

MAX_TORCH_THREADS = 256


def declare_torch_threads(node: Node) -> int:
    """Declare the read-only ``torch_threads`` parameter (0 = torch's default less one, at least
    one), apply it to this process and return the thread count. ValueError for a count outside
    0..MAX_TORCH_THREADS."""
    requested = node.declare_parameter("torch_threads", 0, ParameterDescriptor(
        read_only=True, description="torch intra-op threads; 0 = torch's default less one (a core left to the graph)")).value
    if isinstance(requested, bool) or not isinstance(requested, int) or not 0 <= requested <= MAX_TORCH_THREADS:
        raise ValueError(f"torch_threads must be in 0..{MAX_TORCH_THREADS}, got {requested!r}")
    threads = requested or max(1, torch.get_num_threads() - 1)
    torch.set_num_threads(threads)
    return threads
