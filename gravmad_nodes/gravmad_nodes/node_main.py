"""The one way this project's node executables start, spin and shut down."""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import threading
import time
from collections.abc import Callable

import rclpy
from rclpy.executors import (ConditionReachedException, Executor, ExternalShutdownException, MultiThreadedExecutor,
                             ShutdownException, SingleThreadedExecutor, TimeoutException)
from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node

from .bringup import PARENT_PID_ENV

SPIN_POLL_S = 0.1  # s: how often the spin looks whether the context was shut down
CLEANUP_LIMIT_S = 10.0  # s: a clean-up still running after this is abandoned, with every thread's stack
CALLBACK_GRACE_S = 5.0  # s: running callbacks get this long to end before their node is destroyed
PARENT_POLL_S = 0.5  # s: how often such a node looks whether its parent is still there


class BoundedMultiThreadedExecutor(MultiThreadedExecutor):
    """A MultiThreadedExecutor that takes the next ready callback only when one of its threads is
    free: every node of this project that needs threads spins one.

    rclpy 7.1.6's own takes every ready entity whatever its pool's backlog, and scans the list of
    its unfinished tasks on every spin. Fed faster than its threads run the callbacks (a camera
    at 20 Hz, decoded under the GIL), its queue grew to thousands of tasks and the node spun a
    core for good (measured: the detector beside the bridge at rest, 1.0 core and 1000-3000 tasks
    pending; a bare listener of /clock and one camera that decodes each image, 0.20 cores spun as
    the nodes spin, 0.93 cores and 13 of 100 messages a second with the executor's own spin(),
    against 0.08 cores and every message bounded: benchmarks/executor_cost.py)."""

    def __init__(self, num_threads: int, **kwargs) -> None:
        super().__init__(num_threads, **kwargs)
        self._free = threading.Semaphore(num_threads)

    def _run(self, handler: Callable[[], None]) -> None:
        try:
            handler()
        finally:
            self._free.release()

    def _spin_once_impl(self, timeout_sec: float | None = None,
                        wait_condition: Callable[[], bool] = lambda: False) -> None:
        if not self._free.acquire(timeout=None if timeout_sec is None or timeout_sec < 0 else timeout_sec):
            return  # every thread busy for the whole timeout
        try:
            handler, _, _ = self.wait_for_ready_callbacks(timeout_sec, None, wait_condition)
        except (ExternalShutdownException, ShutdownException, TimeoutException, ConditionReachedException):
            self._free.release()
            return
        self._executor.submit(self._run, handler)
        self._futures.append(handler)
        for future in self._futures[:]:  # at most a few: as many as threads, and the finished
            if future.done():
                self._futures.remove(future)
                future.result()  # raise any exceptions


def stop_executor(executor: Executor, timeout_sec: float = CALLBACK_GRACE_S) -> bool:
    """Stop ``executor`` and wait up to ``timeout_sec`` for the callbacks still running on its
    threads; whether they all ended. rclpy 7.1.6's ``Executor.shutdown`` never waits (it tests
    the flag it has just set), so a node destroyed right after it had a timer of a
    multi-threaded executor publish through a destroyed handle ("cannot use Destroyable because
    destruction was requested", printed at exit) or could block ``destroy_node`` behind it."""
    executor.shutdown(timeout_sec=0)
    pool = getattr(executor, "_executor", None)  # a MultiThreadedExecutor's thread pool
    if pool is not None:
        # Callbacks queued but not started would run on the node's destroyed handles: rclpy keeps
        # the InvalidHandle in their task and prints it at exit ("The following exception was never
        # retrieved: cannot use Destroyable ...", seen at some stops of the graph). They are dropped,
        # and their tasks cancelled (which closes their coroutines, else "never awaited" at exit).
        pool.shutdown(wait=False, cancel_futures=True)
        for task in list(executor._futures):
            if not task.done() and not task.executing():
                try:
                    task.cancel()
                except ValueError:  # it started meanwhile: it runs to its end
                    pass
    return executor._work_tracker.wait(timeout_sec)  # the wait shutdown means to do


def stop_with_parent() -> None:
    """A node started by gravmad-bringup (PARENT_PID_ENV names its pid) stops as on Ctrl-C once
    that process is gone. Each node runs in a session of its own, so a parent that died without
    stopping them (SIGKILL, or SIGTERM to a benchmark that holds a graph: rclpy's handler chains
    SIGTERM to the default action) left the whole graph running (seen: five nodes for 25
    minutes). Polled, not PR_SET_PDEATHSIG, which fires when the starting *thread* ends. The
    variable is dropped, so a process the node starts does not watch a parent it does not have."""
    value = os.environ.pop(PARENT_PID_ENV, "")
    if not value.isdigit():
        return
    parent = int(value)

    def watch() -> None:
        while os.getppid() == parent:  # re-parented (to init or a subreaper) once the parent is gone
            time.sleep(PARENT_POLL_S)
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=watch, name="stop_with_parent", daemon=True).start()


def run_node(make_node: Callable[[], Node], args: list[str] | None = None,
             executor: Callable[[], Executor] | None = None) -> None:
    """Init rclpy, build the node, spin it until Ctrl-C or shutdown, then clean up.

    A Ctrl-C while the node is still being built is a clean exit too: rclpy's signal handler
    shuts the context down, so the constructor fails with RCLError or ValueError, and the
    KeyboardInterrupt itself may only be raised later, while that failure is handled. The
    nested try catches it wherever it lands.

    While the node spins, Ctrl-C raises nothing: rclpy's handler (installed by init, ahead of
    this one) shuts the context down, and that ends the spin. A KeyboardInterrupt raised inside
    the executor can land between a lock's acquire and its ``with`` block (the thread pool's
    semaphore, seen under load): the lock stays held, the pool's workers block for ever, and the
    process never exits. The spin polls the context every SPIN_POLL_S: a shutdown that lands
    just before the executor's wait starts does not wake it (seen: a node that ignored Ctrl-C
    for 30 s, blocked in the wait with its context already shut down).

    The executor is shut down before the node is destroyed: its wait generator, suspended at a
    yield, still holds the node's entity handles, so ``destroy_node`` could not destroy them
    ahead of the node, as rclpy means to (the likely cause of a detector seen blocked in
    ``destroy_when_not_in_use`` for 30 s after its spin had ended; not reproduced). Should the
    clean-up still hang (inside the middleware, where Python cannot interrupt it),
    faulthandler's watchdog, which needs no GIL, writes every thread's stack to stderr after
    CLEANUP_LIMIT_S and exits with status 1: a stopped node never keeps its process, or a
    launch waiting on it, alive.
    """
    spinning = threading.Event()

    def on_sigint(signum: int, frame: object) -> None:
        if not spinning.is_set():
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_sigint)  # before init, which chains rclpy's handler to it
    rclpy.init(args=args)
    stop_with_parent()
    node = None
    spinner = None
    try:
        try:
            node = make_node()
            spinning.set()
            spinner = (executor or SingleThreadedExecutor)()
            spinner.add_node(node)
            while rclpy.ok():
                spinner.spin_once(timeout_sec=SPIN_POLL_S)
        except (RCLError, ValueError):
            if rclpy.ok():
                raise
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        spinning.clear()
        faulthandler.dump_traceback_later(CLEANUP_LIMIT_S, exit=True, file=sys.stderr)
        if spinner is not None:
            stop_executor(spinner)
        if node is not None:
            node.destroy_node()
        try:
            rclpy.try_shutdown()
        except RCLError:  # the signal handler shut the context down between the check and the call
            pass
        faulthandler.cancel_dump_traceback_later()
