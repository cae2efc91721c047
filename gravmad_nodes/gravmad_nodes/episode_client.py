"""One episode through a running graph, as a user drives it: (reset a simulated task,) publish
the instruction on /task_instruction, wait for the policy's ~/episode_result, print success and
the per-stage timings, and save the front camera as a GIF. Used by `gravmad-bringup --task`."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Image
from std_msgs.msg import String

from gravmad_core.fileio import write_gif
from gravmad_interfaces.action import ExecuteKeypose, RunEpisode
from gravmad_interfaces.srv import Detect, MakeGravMap, Plan, ResetTask

from .action_client import ActionClient
from .conversions import image_to_numpy
from .node_main import stop_executor
from .qos import ACTION_QOS_ARGS
from .service_call import CallFailed, call_service
from .status import LATCHED

MAX_FRAMES = 2000  # bounds the memory of a long episode's GIF


class EpisodeClient:
    """A node of its own context next to the graph; spun on a thread, closed in order."""

    def __init__(self, camera_namespace: str = "camera") -> None:
        self.context = Context()
        # No rclpy signal handlers: Ctrl-C belongs to gravmad-bringup, which stops the episode and the graph.
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("gravmad_episode", context=self.context)
        self.frames: list[np.ndarray] = []
        self._last: np.ndarray | None = None  # the last distinct frame
        self.results: list[tuple[float, RunEpisode.Result]] = []
        self._lock = threading.Lock()
        self.node.create_subscription(Image, f"/{camera_namespace}/color/image_raw", self._on_image,
                                      qos_profile_sensor_data)
        self.node.create_subscription(RunEpisode.Result, "/policy/episode_result", self._on_result, LATCHED)
        self._instruction = self.node.create_publisher(String, "/task_instruction", LATCHED)
        self._reset = self.node.create_client(ResetTask, "/sim_bridge/reset_task")
        self._policy_parameters = self.node.create_client(SetParameters, "/policy/set_parameters")
        self._needed = [self.node.create_client(t, n) for t, n in ((Detect, "detect"), (Plan, "plan"),
                                                                    (MakeGravMap, "make_gravmap"))]
        self._execute = ActionClient(self.node, ExecuteKeypose, "execute_keypose", **ACTION_QOS_ARGS)
        # The policy's own endpoint, made after its instruction subscription: another reader of
        # /task_instruction (the recorder) must not pass for it, or the instruction goes out
        # before the policy started, which then ignores it as a stale latched one.
        self._policy = ActionClient(self.node, RunEpisode, "run_episode", **ACTION_QOS_ARGS)
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._executor.spin, daemon=True)
        self._thread.start()

    def _on_image(self, msg: Image) -> None:
        try:
            image = image_to_numpy(msg)
        except ValueError:
            return  # not ours to judge: the policy reports bad frames on its status
        # A bridge on demand sends its frame at rest again (every tick at first): one is enough.
        if self._last is not None and np.array_equal(image, self._last):
            return
        self._last = image
        if len(self.frames) < MAX_FRAMES:
            self.frames.append(image)

    def _on_result(self, msg: RunEpisode.Result) -> None:
        with self._lock:
            self.results.append((time.monotonic(), msg))

    def wait_ready(self, timeout: float, alive: Callable[[], bool], reset: bool) -> str | None:
        """None once the graph serves everything an episode needs; else what is missing."""
        deadline = time.monotonic() + timeout
        clients = self._needed + ([self._reset, self._policy_parameters] if reset else [])
        while time.monotonic() < deadline and alive():
            missing = [c.srv_name for c in clients if not c.service_is_ready()]
            if not self._execute.server_is_ready():
                missing.append("execute_keypose")
            if not self._policy.server_is_ready():
                missing.append("run_episode (the policy node)")
            if not missing:
                return None
            time.sleep(0.2)
        return "the graph did not come up: " + ", ".join(missing) if alive() else "a node exited during start-up"

    def reset(self, task: str, variation: int, seed: int, timeout: float) -> ResetTask.Response:
        """The bridge's answer; CallFailed without one within ``timeout`` s."""
        return call_service(self._reset, ResetTask.Request(task=task, variation=variation, seed=seed), timeout)

    def set_max_steps(self, max_steps: int, timeout: float) -> str | None:
        """Give the policy this keypose limit: None once set, else the policy's reason;
        CallFailed without an answer within ``timeout`` s."""
        request = SetParameters.Request(parameters=[Parameter("max_steps", value=max_steps).to_parameter_msg()])
        (result,) = call_service(self._policy_parameters, request, timeout).results
        return None if result.successful else result.reason

    def run(self, instruction: str, timeout: float, alive: Callable[[], bool]) -> RunEpisode.Result | None:
        """Publish the instruction; the first episode result that arrives after it (None on timeout)."""
        self.frames.clear()
        published = time.monotonic()
        self._instruction.publish(String(data=instruction))
        while time.monotonic() - published < timeout and alive():
            with self._lock:
                fresh = [r for t, r in self.results if t > published]
            if fresh:
                return fresh[0]
            time.sleep(0.1)
        return None

    def close(self) -> None:
        stop_executor(self._executor)
        self._thread.join(timeout=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def report(result: RunEpisode.Result) -> str:
    """The result as printed: success, reason, and a row per stage."""
    lines = [f"success: {result.success}  ({result.message}; {result.steps} steps, {result.duration_s:.1f} s)",
             f"{'stage':16s} {'seconds':>8s} {'count':>6s}"]
    lines += [f"{t.stage:16s} {t.seconds:8.2f} {t.count:6d}" for t in result.timings]
    return "\n".join(lines)


def run_one_episode(instruction: str | None, task: str | None, variation: int, seed: int, task_max_steps: bool,
                    gif: Path, timeout: float, alive: Callable[[], bool], say: Callable[[str], None]) -> int:
    """0 on success, 1 on a failed episode, 2 when the graph could not run it. With ``task_max_steps``
    the policy gets the task's keypose limit, as the bridge reports it at the reset."""
    client = EpisodeClient()
    try:
        missing = client.wait_ready(180.0, alive, reset=bool(task))
        if missing:
            say(f"[episode] error: {missing}")
            return 2
        if task:
            try:
                reset = client.reset(task, variation, seed, 60.0)
                refused = client.set_max_steps(reset.max_steps, 60.0) if reset.success and task_max_steps else None
            except CallFailed as e:
                say(f"[episode] error: {e}")
                return 2
            if not reset.success:
                say(f"[episode] error: reset refused: {reset.message}")
                return 2
            if refused:
                say(f"[episode] error: the policy refused max_steps {reset.max_steps}: {refused}")
                return 2
            instruction = instruction or reset.instruction
        say(f"[episode] instruction: {instruction!r}")
        result = client.run(instruction, timeout, alive)
        if result is None:
            say(f"[episode] error: no episode result within {timeout} s" if alive() else
                "[episode] error: stopped before the episode ended (Ctrl-C, or a node exited)")
            return 2
        say("[episode] " + report(result).replace("\n", "\n[episode] "))
        if client.frames:
            write_gif(gif, client.frames)
            say(f"[episode] gif: {gif} ({len(client.frames)} frames)")
        return 0 if result.success else 1
    finally:
        client.close()
