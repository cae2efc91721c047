"""Helpers for the ROS tests: a fresh rclpy context per test, spun on a thread, bounded waits."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context

from gravmad_nodes.node_main import SPIN_POLL_S, BoundedMultiThreadedExecutor, stop_executor
from gravmad_nodes.service_call import CallFailed, call_service


class Graph:
    """A context with a multi-threaded executor spinning on a thread; nodes added on the way.

    The spin stops before the executor is shut down (as run_node's does): shut down while it
    spun, rclpy 7.1.6 destroyed the guard condition that a running callback then triggered
    (an unhandled thread exception), and callbacks queued after the stop ran on destroyed
    handles ("never retrieved: cannot use Destroyable" at exit)."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = BoundedMultiThreadedExecutor(num_threads=4, context=self.context)
        self.nodes: list[rclpy.node.Node] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._started = False

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=SPIN_POLL_S)

    def add(self, node: rclpy.node.Node) -> rclpy.node.Node:
        self.nodes.append(node)
        self.executor.add_node(node)
        if not self._started:
            self._thread.start()
            self._started = True
        return node

    def node(self, name: str) -> rclpy.node.Node:
        return self.add(rclpy.create_node(name, context=self.context))

    def close(self) -> None:
        self._stop.set()
        if self._started:
            self._thread.join(timeout=5.0)
        stop_executor(self.executor)
        for node in self.nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie does not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ", 1)[1][0] != "Z"
    except FileNotFoundError:
        return False


def wait_for(condition: Callable[[], object], timeout: float, what: str) -> object:
    """Poll ``condition`` until truthy; fail the test with ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.02)
    pytest.fail(f"timed out after {timeout} s waiting for {what}")


def wait_future(future, timeout: float, what: str):
    wait_for(future.done, timeout, what)
    return future.result()


def first_answer(send, timeout: float, what: str, again_after: float = 3.0):
    """The result of the first of the futures ``send()`` returns to complete, ``send()`` called
    again every ``again_after`` s while none has; fails the test after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    futures = []
    while time.monotonic() < deadline:
        futures.append(send())
        again = min(deadline, time.monotonic() + again_after)
        while time.monotonic() < again:
            done = next((f for f in futures if f.done()), None)
            if done is not None:
                return done.result()
            time.sleep(0.02)
    pytest.fail(f"timed out after {timeout} s waiting for {what} ({len(futures)} requests sent)")


def send_goal(action, goal, timeout: float, what: str):
    """The goal handle of the first answer to ``goal``, sent again while unanswered: just after
    discovery Fast DDS may drop the server's response (rmw_fastrtps#704, see
    gravmad_nodes.service_call). Only for goals that the server may receive twice: ones it
    refuses, or runs again harmlessly."""
    return first_answer(lambda: action.send_goal_async(goal), timeout, what)


def call(client, request, timeout: float, what: str):
    """The service's answer (the request sent again while unanswered); fails the test after ``timeout`` s."""
    try:
        return call_service(client, request, timeout)
    except CallFailed as e:
        pytest.fail(f"{what}: {e}")


def make_tiny_checkpoint(folder) -> str:
    """An untrained GravMAD policy small enough for CPU tests, saved as a checkpoint folder:
    it tests the plumbing, not success (the model tests train real ones)."""
    import dataclasses

    import torch

    from gravmad_core.geometry.workspace import WORKSPACE
    from gravmad_core.gravmap import GravMapConfig
    from gravmad_core.model import GravMADPolicy, preset
    from gravmad_core.model.checkpoint import save_checkpoint

    torch.manual_seed(0)
    policy = GravMADPolicy(preset("gravmad", token_dim=60, num_heads=2, fps_tokens=8, num_layers=1,
                                  contrastive_negatives=2), WORKSPACE.lower, WORKSPACE.upper)
    extra = {"train_config": {"num_points": 128}, "gravmap": dataclasses.asdict(GravMapConfig())}
    return str(save_checkpoint(folder, policy, extra=extra))


def get_result(handle, timeout: float, what: str):
    """The result response of an accepted goal, asked again while unanswered: Fast DDS may drop
    it just after discovery (the rclpy#1123 loss is gravmad_nodes.action_client's to prevent).
    Asking for a result again is harmless: the server keeps it."""
    return first_answer(handle.get_result_async, timeout, what)
