"""The node runner (gravmad_nodes.node_main.run_node): Ctrl-C while a node spins is a clean exit
and raises nothing inside the executor. Raised there, the KeyboardInterrupt once left the thread
pool's semaphore lock held (it landed between the lock's acquire and its ``with`` block): the
pool's workers blocked for ever, and the node ignored SIGINT and SIGTERM until it was killed
(2 of 32 runs of the main job on a loaded machine). That race cannot be forced in a test;
its cause can: a callback running when Ctrl-C comes runs to its end, and the process exits (with
a MultiThreadedExecutor the old runner hung at exit here every time). And the executor is stopped
with its running callbacks waited for before the node is destroyed (rclpy's shutdown does not
wait). A node that gravmad-bringup started stops cleanly once that process is gone."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import threading
import time

import pytest
from std_msgs.msg import String

from gravmad_nodes.node_main import stop_executor
from ros_helpers import process_alive

SCRIPT = textwrap.dedent("""
    import os, signal, sys, time
    import rclpy
    from rclpy.executors import MultiThreadedExecutor
    from gravmad_nodes.node_main import run_node

    def make():
        node = rclpy.create_node("run_node_probe")

        def on_tick():
            timer.cancel()
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C in the middle of a callback
            t0 = time.monotonic()
            while time.monotonic() - t0 < 0.3:
                pass
            print("the callback ran to its end", flush=True)

        timer = node.create_timer(0.05, on_tick)
        return node

    run_node(make, [], executor=MultiThreadedExecutor if sys.argv[1] == "multi" else None)
    print("clean exit", flush=True)
""")


@pytest.mark.parametrize("kind", ["single", "multi"])  # rclpy.spin (the bridge) and a MultiThreadedExecutor
def test_ctrl_c_during_a_callback_lets_it_finish_and_exits_cleanly(kind: str) -> None:
    try:
        proc = subprocess.run([sys.executable, "-c", SCRIPT, kind], capture_output=True, text=True, timeout=30,
                              env=os.environ)
    except subprocess.TimeoutExpired:
        pytest.fail("the node did not exit within 30 s of Ctrl-C")
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stdout + proc.stderr
    # In that order with rclpy.spin; a MultiThreadedExecutor's spin may end before its worker does.
    assert sorted(proc.stdout.splitlines()) == ["clean exit", "the callback ran to its end"], proc.stdout


HANGING_CLEANUP = textwrap.dedent("""
    import time
    import rclpy
    from gravmad_nodes import node_main

    class Stuck(rclpy.node.Node):
        def __init__(self):
            super().__init__("run_node_stuck")
            self.create_timer(0.05, lambda: rclpy.try_shutdown())  # the node is asked to stop

        def destroy_node(self):
            while True:  # a clean-up that never ends (seen inside the middleware)
                time.sleep(1.0)

    node_main.CLEANUP_LIMIT_S = 1.0
    node_main.run_node(Stuck, [])
""")


def test_a_hanging_clean_up_ends_the_process_with_every_threads_stack() -> None:
    try:
        proc = subprocess.run([sys.executable, "-c", HANGING_CLEANUP], capture_output=True, text=True, timeout=30,
                              env=os.environ)
    except subprocess.TimeoutExpired:
        pytest.fail("a node whose clean-up hangs kept its process alive for 30 s")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Timeout (0:00:01)!" in proc.stderr and "in destroy_node" in proc.stderr, proc.stderr


def test_stop_executor_waits_for_a_running_callback_before_the_node_goes(graph) -> None:
    """rclpy's own Executor.shutdown returns while a callback still runs on a worker thread: the
    node destroyed next had that callback publish through a destroyed handle."""
    node = graph.node("stop_probe")
    pub = node.create_publisher(String, "/stop_probe", 10)
    started, ended = threading.Event(), threading.Event()

    def on_tick() -> None:
        timer.cancel()
        started.set()
        time.sleep(0.5)
        pub.publish(String(data="still here"))  # InvalidHandle once the node is destroyed
        ended.set()

    timer = node.create_timer(0.01, on_tick)
    assert started.wait(10.0)
    assert stop_executor(graph.executor, 5.0) and ended.is_set()


QUEUED_CALLBACKS = textwrap.dedent("""
    import gc, threading, time
    import rclpy
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import MultiThreadedExecutor
    from gravmad_nodes.node_main import stop_executor

    rclpy.init()
    node = rclpy.create_node("queued_probe")
    group = ReentrantCallbackGroup()
    busy = threading.Event()

    def slow() -> None:
        busy.set()
        time.sleep(0.3)

    node.create_timer(0.001, slow, callback_group=group)
    for _ in range(8):
        node.create_timer(0.001, lambda: None, callback_group=group)
    executor = MultiThreadedExecutor(num_threads=1)  # one worker, busy: the other callbacks queue
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.01)

    spinner = threading.Thread(target=spin)
    spinner.start()
    busy.wait(10.0)
    time.sleep(0.1)
    stop.set()
    spinner.join()
    stop_executor(executor, 5.0)
    node.destroy_node()
    time.sleep(0.5)  # a queued callback that still runs does so now, on destroyed handles
    gc.collect()
    rclpy.try_shutdown()
    print("done", flush=True)
""")


def test_callbacks_still_queued_when_the_executor_stops_never_run_on_destroyed_handles() -> None:
    """A MultiThreadedExecutor's callbacks queued behind a busy worker ran after the node was
    destroyed: each printed "The following exception was never retrieved: cannot use Destroyable
    because destruction was requested" at exit (9 here before stop_executor dropped them)."""
    proc = subprocess.run([sys.executable, "-W", "ignore::UserWarning", "-c", QUEUED_CALLBACKS], capture_output=True,
                          text=True, timeout=60, env=os.environ)
    assert proc.returncode == 0 and proc.stdout.strip() == "done", proc.stdout + proc.stderr
    assert "never retrieved" not in proc.stderr and "never awaited" not in proc.stderr, proc.stderr


@pytest.mark.filterwarnings("ignore:MultiThreadedExecutor is used with a single thread")  # one: the plainest case
@pytest.mark.parametrize("threads", [1, 2])
def test_a_busy_bounded_executor_takes_no_more_callbacks_than_it_has_threads(threads: int) -> None:
    """rclpy's MultiThreadedExecutor took every ready callback while its threads were busy: fed
    faster than they ran (a camera at 20 Hz), its queue grew to thousands of tasks and the node
    spun a core. Here timers always ready and a slow callback: the bounded executor has at most
    one unfinished task per thread (rclpy's own: 53 with one thread, measured)."""
    import rclpy
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.context import Context

    from gravmad_nodes.node_main import BoundedMultiThreadedExecutor

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bounded_probe", context=context)
    runs: list[int] = []

    def slow() -> None:
        runs.append(1)
        time.sleep(0.02)

    group = ReentrantCallbackGroup()
    for _ in range(4):
        node.create_timer(0.001, slow, callback_group=group)
    executor = BoundedMultiThreadedExecutor(num_threads=threads, context=context)
    executor.add_node(node)
    stop, most = threading.Event(), [0]

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.01)
            most[0] = max(most[0], sum(not f.done() for f in executor._futures))

    spinner = threading.Thread(target=spin)
    spinner.start()
    time.sleep(1.0)
    stop.set()
    spinner.join(5.0)
    stop_executor(executor)
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    assert len(runs) >= 10 * threads, len(runs)  # it ran them: up to 50 a thread in the second
    assert most[0] <= threads, most[0]


ORPHAN = textwrap.dedent("""
    import os, sys
    import rclpy
    from gravmad_nodes.node_main import run_node

    def make():
        open(sys.argv[1], "a").write(f"{os.getpid()}\\n")
        return rclpy.create_node("orphan_probe")

    run_node(make, [])
    open(sys.argv[1], "a").write("clean exit\\n")
""")

PARENT = textwrap.dedent("""
    import sys, time
    from gravmad_nodes.bringup import Bringup

    Bringup({"probe": [sys.executable, "-c", sys.argv[1], sys.argv[2]]}, shutdown_timeout=10.0).start()
    time.sleep(600)
""")


def test_a_node_whose_bringup_was_killed_stops_by_itself(tmp_path) -> None:
    log = tmp_path / "node.log"
    parent = subprocess.Popen([sys.executable, "-c", PARENT, ORPHAN, str(log)], env=os.environ,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60.0
        while not (log.exists() and log.read_text().strip()):
            assert time.monotonic() < deadline and parent.poll() is None, "the node did not start"
            time.sleep(0.05)
        pid = int(log.read_text().split()[0])
        time.sleep(0.5)  # spinning
        parent.kill()  # SIGKILL: bringup stops nothing
        parent.wait()
        deadline = time.monotonic() + 30.0
        while process_alive(pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        alive = process_alive(pid)
        if alive:
            os.kill(pid, 9)
        assert not alive, "the node kept running 30 s after its bringup was killed"
        assert log.read_text().split()[1:] == ["clean", "exit"], log.read_text()
    finally:
        if parent.poll() is None:
            parent.kill()
