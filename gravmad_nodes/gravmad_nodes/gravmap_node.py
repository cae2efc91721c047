"""The GravMap node: the `make_gravmap` service, a sub-goal over the current scene -> a GravMap
(paper Algorithm 1, gravmad_core.gravmap.GravMapGenerator).

The scene is the depth frame (with camera_info and pose) of the request's `scene_stamp` or a
later one (the policy passes the frame it predicts from), else the first received after the
request, back-projected into the base frame. The map's parameters and workspace come from the policy's
checkpoint (`checkpoint`); without one, the paper's values over the default workspace. The
policy builds its own GravMap of the same sub-goal from its point subsample, as in training;
this one is the map to inspect (RViz) and the GravMap stage of the graph. The GravMap goes out in the response and on
~/gravmap as sensor_msgs/PointCloud2 with float32 fields x, y, z (base frame, m), cost, gripper.
"""

from __future__ import annotations

import time
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header

from gravmad_core.geometry.pointcloud import depth_to_points
from gravmad_core.geometry.workspace import WORKSPACE, WorkspaceBounds
from gravmad_core.gravmap import GravMapConfig, GravMapError, GravMapGenerator
from gravmad_core.model.checkpoint import CheckpointError, read_checkpoint_meta
from gravmad_interfaces.srv import MakeGravMap

from .conversions import gravmap_to_cloud, scene_stamp_ns, sub_goal_from_msg
from .inputs import CameraInput, InputTimeout
from .node_main import BoundedMultiThreadedExecutor, run_node
from .parameters import INPUT_TIMEOUT_RANGE, check_ranges
from .qos import SERVICE_QOS
from .status import LATCHED, StatusReporter


def generator_for(checkpoint: str) -> GravMapGenerator:
    """The GravMap generator of a checkpoint's training ('' = the paper's values, default workspace)."""
    if not checkpoint:
        return GravMapGenerator(GravMapConfig(), WORKSPACE)
    meta = read_checkpoint_meta(checkpoint)
    return GravMapGenerator(GravMapConfig(**meta["gravmap"]),
                            WorkspaceBounds(tuple(meta["workspace_lower"]), tuple(meta["workspace_upper"])))


class GravMapNode(Node):
    """Builds one GravMap per request from a fresh depth frame."""

    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to rclpy's Node (context, parameter_overrides: tests use them)."""
        super().__init__("gravmap", **node_kwargs)
        read_only = ParameterDescriptor(read_only=True)
        self.declare_parameter("checkpoint", "", ParameterDescriptor(
            read_only=True, description="policy checkpoint folder whose GravMap settings and workspace to use"))
        self.declare_parameter("camera_namespace", "camera", read_only)
        self.declare_parameter("base_frame", "panda_link0", read_only)
        self.declare_parameter("input_timeout_s", 2.0, ParameterDescriptor(
            description="s to wait for a depth frame newer than the request"))
        self.add_on_set_parameters_callback(self._validate_parameters)
        check = self._validate_parameters([self.get_parameter("input_timeout_s")])
        if not check.successful:
            raise ValueError(check.reason)
        try:
            self._generator = generator_for(self.get_parameter("checkpoint").value)
        except (CheckpointError, KeyError, TypeError) as e:
            raise ValueError(f"checkpoint {self.get_parameter('checkpoint').value!r}: {e}") from None

        self._report = StatusReporter(self)
        self._camera = CameraInput(self, self.get_parameter("camera_namespace").value, self._report, rgb=False)
        self._pub = self.create_publisher(PointCloud2, "~/gravmap", LATCHED)
        # One request at a time, queued: a thread blocked per request would starve the inputs and /clock
        # once requests outnumber the executor's threads (a burst of preempted episodes did).
        self.create_service(MakeGravMap, "make_gravmap", self.on_make_gravmap, qos_profile=SERVICE_QOS,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self._report(f"ready: {self._generator.cfg.num_points} points a map")

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        return check_ranges(params, {"input_timeout_s": INPUT_TIMEOUT_RANGE})

    def on_make_gravmap(self, request: MakeGravMap.Request, response: MakeGravMap.Response) -> MakeGravMap.Response:
        asked = time.monotonic()
        try:
            goal = sub_goal_from_msg(request.sub_goal)
            frame = self._camera.wait(after=asked, timeout=self.get_parameter("input_timeout_s").value,
                                      stamp_ns=scene_stamp_ns(request.scene_stamp))
            scene = self._generator.prepare(depth_to_points(frame.depth, frame.K, frame.T_base_cam).reshape(-1, 3))
            gravmap = self._generator.generate(scene, goal.position, goal.gripper_at, goal.gripper_before)
        except (GravMapError, InputTimeout, ValueError) as e:
            response.success, response.message = False, f"no GravMap: {e}"
            self._report(f"error: {response.message}")
            return response
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id=self.get_parameter("base_frame").value)
        response.gravmap = gravmap_to_cloud(gravmap, header)
        response.success = True
        response.message = f"{len(gravmap)} points for {goal.text!r}"
        self._pub.publish(response.gravmap)
        return response


def main(args: list[str] | None = None) -> None:
    run_node(GravMapNode, args, executor=lambda: BoundedMultiThreadedExecutor(num_threads=2))


if __name__ == "__main__":
    main()
