"""The detector node: the `detect` service, instruction -> scene context on the scene as it is now.

Backends (parameters `backend` and `selector`, gravmad_core.foundation.build_foundation):
`manual` = the simulator's ground truth from the sim bridge's ~/ground_truth (the paper's
Manual setting); `som` = Set-of-Mark fused over the RGB-D cameras (`camera_namespaces`), the
marks picked by the offline selector or a vision-language model (`vlm`, JSON only). Each
answer also goes out as ~/context (SceneContext), ~/context_markers (MarkerArray) and
~/som_image (the marks of every view in a mosaic, or the context drawn on the first camera). Errors go to the response and to ~/status.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from gravmad_core.foundation import (CameraView, DetectionError, FoundationSettings, GroundTruthObject, LlmError,
                                    Observation, SomDetector, build_foundation)
from gravmad_core.foundation.som import mosaic
from gravmad_core.foundation.viz import draw_context
from gravmad_core.motion import panda
from gravmad_interfaces.msg import SceneContext
from gravmad_interfaces.srv import Detect

from .conversions import (context_markers, context_to_msg, ground_truth_from_msg, numpy_to_image, scene_stamp_ns,
                          stamp_to_ns)
from .inputs import CameraFrame, CameraInput, InputTimeout, JointInput, Latest, is_fresh
from .node_main import BoundedMultiThreadedExecutor, run_node
from .parameters import INPUT_TIMEOUT_RANGE, check_ranges
from .qos import SERVICE_QOS
from .status import LATCHED, StatusReporter
from .world_time import WorldStalled, WorldTimer

class DetectorNode(Node):
    """Answers `detect` from the first camera frame (and ground truth) received after the request."""

    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to rclpy's Node (context, parameter_overrides: tests use them)."""
        super().__init__("detector", **node_kwargs)
        read_only = ParameterDescriptor(read_only=True)
        self.declare_parameter("backend", "manual", ParameterDescriptor(
            read_only=True, description="manual (simulator ground truth) | som (Set-of-Mark on RGB-D)"))
        self.declare_parameter("selector", "offline", ParameterDescriptor(
            read_only=True, description="som: how marks are picked, offline (scene vocabulary) | vlm"))
        self.declare_parameter("llm_config", "", ParameterDescriptor(
            read_only=True, description="vlm: YAML of LLM settings; '' = defaults and GRAVMAD_LLM_* variables"))
        self.declare_parameter("fallback", True, ParameterDescriptor(
            read_only=True, description="vlm: select offline when the model gives no usable answer"))
        self.declare_parameter("camera_namespaces", ["camera"], ParameterDescriptor(
            read_only=True, description="RGB-D cameras (som fuses them all; manual draws on the first)"))
        self.declare_parameter("ground_truth_topic", "/sim_bridge/ground_truth", read_only)
        self.declare_parameter("base_frame", "panda_link0", read_only)
        self.declare_parameter("input_timeout_s", 2.0, ParameterDescriptor(
            description="s to wait for a camera frame / ground truth newer than the request"))
        self.add_on_set_parameters_callback(self._validate_parameters)
        check = self._validate_parameters([self.get_parameter("input_timeout_s")])
        if not check.successful:
            raise ValueError(check.reason)
        backend = self.get_parameter("backend").value
        self._detector, _ = build_foundation(FoundationSettings(
            detector=backend, selector=self.get_parameter("selector").value,
            llm_config=self.get_parameter("llm_config").value or None, fallback=self.get_parameter("fallback").value))

        self._report = StatusReporter(self)
        self._cameras = [CameraInput(self, ns, self._report) for ns in self.get_parameter("camera_namespaces").value]
        self._joints = JointInput(self, self._report)
        self._ground_truth = Latest()  # (receipt, the node's clock then, header stamp ns, objects, table z)
        self.create_subscription(SceneContext, self.get_parameter("ground_truth_topic").value, self.on_ground_truth,
                                 LATCHED, callback_group=MutuallyExclusiveCallbackGroup())
        self._context_pub = self.create_publisher(SceneContext, "~/context", LATCHED)
        self._marker_pub = self.create_publisher(MarkerArray, "~/context_markers", LATCHED)
        self._image_pub = self.create_publisher(Image, "~/som_image", LATCHED)
        # One request at a time, queued: a thread blocked per request would starve the inputs and /clock
        # once requests outnumber the executor's threads (a burst of preempted episodes did).
        self.create_service(Detect, "detect", self.on_detect, qos_profile=SERVICE_QOS,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self._report(f"ready: backend {backend}")

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        return check_ranges(params, {"input_timeout_s": INPUT_TIMEOUT_RANGE})

    def on_ground_truth(self, msg: SceneContext) -> None:
        try:
            objects = ground_truth_from_msg(msg)
            if not math.isfinite(msg.table_height):
                raise ValueError(f"table_height {msg.table_height} is not finite")
        except ValueError as e:
            self._report(f"error: ignored the ground truth: {e}", throttle=True)
            return
        received = time.monotonic(), self.get_clock().now().nanoseconds
        self._ground_truth.set((*received, stamp_to_ns(msg.header.stamp), objects, msg.table_height))

    def on_detect(self, request: Detect.Request, response: Detect.Response) -> Detect.Response:
        asked = time.monotonic(), scene_stamp_ns(request.scene_stamp) or self.get_clock().now().nanoseconds
        try:
            response.context = self._detect(request.instruction, *asked)
            response.success = True
            response.message = f"{len(response.context.objects)} objects ({self.get_parameter('backend').value})"
            self._report(f"detected: {response.message}")
        except (DetectionError, InputTimeout, LlmError, ValueError) as e:
            response.success, response.message = False, f"detection failed: {e}"
            self._report(f"error: {response.message}")
        return response

    def _detect(self, instruction: str, asked: float, asked_ns: int) -> SceneContext:
        """The context from inputs received after ``asked`` (monotonic s) or stamped at or after
        ``asked_ns`` (the request's scene stamp, else the node's clock then): the scene as it is now."""
        timeout = self.get_parameter("input_timeout_s").value
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id=self.get_parameter("base_frame").value)
        joints = self._joints.latest()
        q = joints.positions[:panda.ARM_DOF] if joints is not None else None
        if isinstance(self._detector, SomDetector):
            views = tuple(_view(c.namespace, c.wait(after=asked, timeout=timeout, stamp_ns=asked_ns))
                          for c in self._cameras)
            result = self._detector.run(instruction, Observation(views=views, joint_positions=q))
            context, image = result.context, mosaic(list(result.images.values()))
        else:
            objects, table_height = self._wait_ground_truth(asked, asked_ns, timeout)
            observation = Observation(ground_truth=objects, joint_positions=q, table_height=table_height)
            context = self._detector.detect(instruction, observation)
            frame = self._cameras[0].latest()  # only drawn on: the ground truth is the scene
            image = None if frame is None else draw_context(_view(self._cameras[0].namespace, frame), context)
        msg = context_to_msg(context, instruction, header)
        self._context_pub.publish(msg)
        self._marker_pub.publish(context_markers(msg))
        if image is not None:
            self._image_pub.publish(numpy_to_image(np.ascontiguousarray(image), "rgb8", header))
        return msg

    def _wait_ground_truth(self, after: float, after_ns: int,
                           timeout: float) -> tuple[tuple[GroundTruthObject, ...], float]:
        """The first ground truth received after ``after`` (monotonic s) or stamped at or after
        ``after_ns``; ``timeout`` counts the node's clock (simulated time in simulation)."""
        try:
            latest = self._ground_truth.wait(lambda g: is_fresh(*g[:3], after, after_ns), WorldTimer(self.get_clock()),
                                             timeout, None)
        except WorldStalled as e:
            raise InputTimeout(f"{e}, waiting for the ground truth") from None
        if latest is None:
            raise InputTimeout(f"no ground truth on {self.get_parameter('ground_truth_topic').value} within "
                               f"{timeout} s: the manual backend needs the sim bridge")
        return latest[3:]


def _view(name: str, frame: CameraFrame) -> CameraView:
    return CameraView(name, frame.rgb, frame.depth, frame.K, frame.T_base_cam)


def main(args: list[str] | None = None) -> None:
    run_node(DetectorNode, args, executor=lambda: BoundedMultiThreadedExecutor(num_threads=3))


if __name__ == "__main__":
    main()
