"""numpy <-> ROS message conversions for the nodes (no cv_bridge, tf2 or sensor_msgs_py here).

Every decoder checks sizes and values and raises ValueError with the reason: a malformed
message must produce an error on the status topic, never a crash or a motion.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Pose
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import CameraInfo, Image, JointState
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg
from trajectory_msgs.msg import JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from gravmad_core.motion.collision import Obstacle
from gravmad_core.motion.trajectory import JointTrajectory

_IMAGE_DTYPES = {
    "rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "mono8": (np.uint8, 1),
    "16UC1": (np.uint16, 1), "mono16": (np.uint16, 1), "32FC1": (np.float32, 1),
}


def image_to_numpy(msg: Image) -> np.ndarray:
    """(H, W) or (H, W, C) array of an Image, after checking encoding, step and data size."""
    if msg.encoding not in _IMAGE_DTYPES:
        raise ValueError(f"unsupported image encoding {msg.encoding!r}; expected one of {sorted(_IMAGE_DTYPES)}")
    dtype, channels = _IMAGE_DTYPES[msg.encoding]
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    row = msg.width * channels * dt.itemsize
    if msg.width == 0 or msg.height == 0:
        raise ValueError(f"empty image {msg.width}x{msg.height}")
    if msg.step < row:
        raise ValueError(f"image step {msg.step} < width {msg.width} x {channels} x {dt.itemsize} bytes")
    if len(msg.data) != msg.step * msg.height:
        raise ValueError(f"image data has {len(msg.data)} bytes, expected step {msg.step} x height {msg.height}")
    rows = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(msg.height, msg.step)[:, :row]
    image = rows.copy().view(dt).reshape(msg.height, msg.width, channels).astype(dt.newbyteorder("="))
    return image[..., 0] if channels == 1 else image


def depth_to_metres(msg: Image) -> np.ndarray:
    """(H, W) float32 metres of an aligned depth image (32FC1 metres or 16UC1 millimetres)."""
    if msg.encoding not in ("32FC1", "16UC1", "mono16"):
        raise ValueError(f"depth encoding {msg.encoding!r}; expected 32FC1 (m) or 16UC1 (mm)")
    depth = image_to_numpy(msg)
    return depth.astype(np.float32) / 1000.0 if depth.dtype == np.uint16 else depth


def camera_matrix(msg: CameraInfo, shape: tuple[int, int]) -> np.ndarray:
    """K (3, 3) of a CameraInfo that matches an image of ``shape`` (H, W)."""
    if (msg.height, msg.width) != tuple(shape):
        raise ValueError(f"camera_info is {msg.width}x{msg.height}, the image {shape[1]}x{shape[0]}")
    K = np.asarray(msg.k, dtype=float).reshape(3, 3)
    if not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"camera_info has an invalid K {K.ravel().tolist()}")
    return K


def pose_to_arrays(pose: Pose) -> tuple[np.ndarray, np.ndarray]:
    """Position (3,) and xyzw quaternion (4,) of a Pose, unchecked."""
    p, q = pose.position, pose.orientation
    return np.array([p.x, p.y, p.z]), np.array([q.x, q.y, q.z, q.w])


def pose_to_matrix(pose: Pose) -> np.ndarray:
    """(4, 4) transform of a Pose; ValueError if non-finite or the quaternion is not unit."""
    pos, quat = pose_to_arrays(pose)
    norm = float(np.linalg.norm(quat))
    if not (np.all(np.isfinite(pos)) and np.isfinite(norm)) or abs(norm - 1.0) > 1e-3:
        raise ValueError(f"invalid pose: position {pos.tolist()}, orientation {quat.tolist()}")
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(quat / norm).as_matrix()
    T[:3, 3] = pos
    return T


def joint_arrays(msg: JointState, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities of ``names`` (in that order) from a JointState; ValueError if
    a name is missing, the arrays do not match the names, or a value is not finite."""
    if len(msg.position) != len(msg.name) or len(msg.velocity) not in (0, len(msg.name)):
        raise ValueError(f"joint_states: {len(msg.name)} names, {len(msg.position)} positions, "
                         f"{len(msg.velocity)} velocities")
    index = {n: i for i, n in enumerate(msg.name)}
    missing = [n for n in names if n not in index]
    if missing:
        raise ValueError(f"joint_states lacks {missing}")
    pos = np.array([msg.position[index[n]] for n in names], dtype=float)
    vel = np.array([msg.velocity[index[n]] for n in names], dtype=float) if len(msg.velocity) else np.zeros(len(names))
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
        raise ValueError("joint_states has non-finite values")
    return pos, vel


def seconds_to_duration(t: float) -> Duration:
    ns = int(round(t * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def trajectory_to_msg(trajectory: JointTrajectory, joint_names: Sequence[str]) -> JointTrajectoryMsg:
    """A JointTrajectory message (stamp 0: start on receipt, as ros2_control does)."""
    msg = JointTrajectoryMsg(joint_names=list(joint_names))
    for t, q, v in zip(trajectory.times, trajectory.positions, trajectory.velocities):
        msg.points.append(JointTrajectoryPoint(
            positions=q.tolist(), velocities=v.tolist(), time_from_start=seconds_to_duration(float(t))))
    return msg


def markers_to_obstacles(msg: MarkerArray) -> list[Obstacle]:
    """Obstacles from a MarkerArray of CUBE / CYLINDER / SPHERE markers (ns = name, scale =
    full size, base frame); other marker types are skipped."""
    out = []
    for m in msg.markers:
        s, pos, quat = m.scale, m.pose.position, m.pose.orientation
        if m.type == Marker.CUBE:
            shape, size = "box", (s.x / 2, s.y / 2, s.z / 2)
        elif m.type == Marker.CYLINDER:
            shape, size = "cylinder", (s.x / 2, s.z)
        elif m.type == Marker.SPHERE:
            shape, size = "sphere", (s.x / 2,)
        else:
            continue
        out.append(Obstacle(m.ns or f"marker{m.id}", shape, size, (pos.x, pos.y, pos.z), (quat.x, quat.y, quat.z, quat.w)))
    return out
