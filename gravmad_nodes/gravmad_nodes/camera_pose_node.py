"""The camera pose node: a calibrated camera pose on <ns>/pose, stamped like the depth frames.

On a real robot the camera driver knows nothing of the base frame. This node republishes the
hand-eye calibration (parameters, usually from a calibration YAML) with the stamp of every
aligned-depth camera_info, so consumers match depth, camera_info and pose by stamp as in simulation.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo

from .node_main import run_node


class CameraPoseNode(Node):
    """Stamps the calibrated optical-frame pose (base frame) with each depth camera_info's stamp."""

    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to rclpy's Node (context, parameter_overrides: tests use them)."""
        super().__init__("camera_pose", **node_kwargs)
        read_only = ParameterDescriptor(read_only=True)
        self.declare_parameter("camera_namespace", "camera", read_only)
        self.declare_parameter("base_frame", "panda_link0", read_only)
        self.declare_parameter("position", [0.0, 0.0, 0.0], read_only)  # m, base frame
        self.declare_parameter("orientation", [0.0, 0.0, 0.0, 1.0], read_only)  # xyzw, optical frame
        position = np.asarray(self.get_parameter("position").value, dtype=float)
        orientation = np.asarray(self.get_parameter("orientation").value, dtype=float)
        if position.shape != (3,) or orientation.shape != (4,) or not np.all(np.isfinite([*position, *orientation])):
            raise ValueError("position needs 3 and orientation 4 finite values")
        norm = float(np.linalg.norm(orientation))
        if abs(norm - 1.0) > 1e-3:
            raise ValueError(f"orientation {orientation.tolist()} is not a unit quaternion")
        self._pose = PoseStamped()
        self._pose.header.frame_id = self.get_parameter("base_frame").value
        p, q = self._pose.pose.position, self._pose.pose.orientation
        p.x, p.y, p.z = position.tolist()
        q.x, q.y, q.z, q.w = (orientation / norm).tolist()
        ns = self.get_parameter("camera_namespace").value
        self._pub = self.create_publisher(PoseStamped, f"/{ns}/pose", qos_profile_sensor_data)
        # The aligned depth's camera_info: depth images are what the consumers match poses to.
        self.create_subscription(CameraInfo, f"/{ns}/aligned_depth_to_color/camera_info", self.on_camera_info,
                                 qos_profile_sensor_data)

    def on_camera_info(self, msg: CameraInfo) -> None:
        self._pose.header.stamp = msg.header.stamp
        self._pub.publish(self._pose)


def main(args: list[str] | None = None) -> None:
    run_node(CameraPoseNode, args)


if __name__ == "__main__":
    main()
