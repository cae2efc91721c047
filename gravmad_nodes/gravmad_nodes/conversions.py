"""numpy <-> ROS message conversions for the nodes (no cv_bridge, tf2 or sensor_msgs_py here).

Every decoder checks sizes and values and raises ValueError with the reason: a malformed
message must produce an error on the status topic, never a crash or a motion.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import KeyValue
from geometry_msgs.msg import Pose
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2, PointField
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg
from trajectory_msgs.msg import JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from gravmad_core.foundation import context as core
from gravmad_core.gravmap import COLUMNS
from gravmad_core.motion.collision import Obstacle
from gravmad_core.motion.trajectory import JointTrajectory
from gravmad_interfaces import msg as gm

_IMAGE_DTYPES = {
    "rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "mono8": (np.uint8, 1),
    "16UC1": (np.uint16, 1), "mono16": (np.uint16, 1), "32FC1": (np.float32, 1),
}


def check_image(msg: Image) -> tuple[np.dtype, int]:
    """The pixel dtype (with the message's byte order) and channels of an Image whose encoding,
    size, step and data length are consistent; ValueError says what is not."""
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
    return dt, channels


def image_to_numpy(msg: Image) -> np.ndarray:
    """(H, W) or (H, W, C) array of an Image, after check_image."""
    dt, channels = check_image(msg)
    row = msg.width * channels * dt.itemsize
    rows = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(msg.height, msg.step)[:, :row]
    image = rows.copy().view(dt).reshape(msg.height, msg.width, channels).astype(dt.newbyteorder("="))
    return image[..., 0] if channels == 1 else image


def numpy_to_image(array: np.ndarray, encoding: str, header: Header) -> Image:
    """Image of a contiguous (H, W) or (H, W, C) array (little-endian)."""
    array = np.ascontiguousarray(array)
    h, w = array.shape[:2]
    return Image(header=header, height=h, width=w, encoding=encoding, is_bigendian=0,
                 step=array.strides[0], data=array.tobytes())


def _check_depth_encoding(msg: Image) -> None:
    if msg.encoding not in ("32FC1", "16UC1", "mono16"):
        raise ValueError(f"depth encoding {msg.encoding!r}; expected 32FC1 (m) or 16UC1 (mm)")


def check_depth(msg: Image) -> None:
    """ValueError unless an aligned depth image (32FC1 metres or 16UC1 millimetres) passes check_image."""
    _check_depth_encoding(msg)
    check_image(msg)


def depth_to_metres(msg: Image) -> np.ndarray:
    """(H, W) float32 metres of an aligned depth image (32FC1 metres or 16UC1 millimetres)."""
    _check_depth_encoding(msg)
    depth = image_to_numpy(msg)  # checks the layout
    return depth.astype(np.float32) / 1000.0 if depth.dtype == np.uint16 else depth


def camera_matrix(msg: CameraInfo, shape: tuple[int, int]) -> np.ndarray:
    """K (3, 3) of a CameraInfo that matches an image of ``shape`` (H, W)."""
    if (msg.height, msg.width) != tuple(shape):
        raise ValueError(f"camera_info is {msg.width}x{msg.height}, the image {shape[1]}x{shape[0]}")
    K = np.asarray(msg.k, dtype=float).reshape(3, 3)
    if not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"camera_info has an invalid K {K.ravel().tolist()}")
    return K


def camera_info_msg(K: np.ndarray, shape: tuple[int, int], header: Header) -> CameraInfo:
    """CameraInfo of an undistorted pinhole camera: K (3, 3), image ``shape`` (H, W)."""
    h, w = shape
    return CameraInfo(header=header, height=h, width=w, distortion_model="plumb_bob", d=[0.0] * 5,
                      k=K.ravel().tolist(), r=np.eye(3).ravel().tolist(),
                      p=np.hstack([K, np.zeros((3, 1))]).ravel().tolist())


def matrix_to_pose(T: np.ndarray) -> Pose:
    """Pose of a (4, 4) rigid transform."""
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = T[:3, 3].tolist()
    o = pose.orientation
    o.x, o.y, o.z, o.w = Rotation.from_matrix(T[:3, :3]).as_quat().tolist()
    return pose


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


def stamp_to_ns(stamp: Time) -> int:
    """A header stamp in nanoseconds; any sec and nanosec (rclpy's Time.from_msg refuses a negative
    sec, which a hostile message may carry, with an exception in the subscriber's callback)."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def scene_stamp_ns(stamp: Time | None) -> int | None:
    """The nanoseconds of a stamp that names a scene; None for none or a zero stamp (not set: the
    scene is whatever arrives after the request)."""
    return (stamp_to_ns(stamp) or None) if stamp is not None else None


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


MAX_OBSTACLE_SIZE = 3.0  # m: a marker larger than this along any axis is no obstacle of a table scene
MAX_OBSTACLES = 1000


def markers_to_obstacles(msg: MarkerArray) -> list[Obstacle]:
    """Obstacles from a MarkerArray of CUBE / CYLINDER / SPHERE markers (ns = name, scale =
    full size, base frame); other marker types are skipped. ValueError on a marker that is not
    finite, not a positive size up to MAX_OBSTACLE_SIZE, or not a rotation, or on more than
    MAX_OBSTACLES markers: the whole array is refused, never a part of it."""
    if len(msg.markers) > MAX_OBSTACLES:
        raise ValueError(f"{len(msg.markers)} markers, at most {MAX_OBSTACLES}")
    out = []
    for m in msg.markers:
        if m.type not in (Marker.CUBE, Marker.CYLINDER, Marker.SPHERE):
            continue
        name = m.ns or f"marker{m.id}"
        scale = _finite(_xyz(m.scale), f"marker {name!r} scale")
        position = _finite(_xyz(m.pose.position), f"marker {name!r} position")
        quat = _finite((*_xyz(m.pose.orientation), m.pose.orientation.w), f"marker {name!r} orientation")
        if not np.all((scale > 0) & (scale <= MAX_OBSTACLE_SIZE)):
            raise ValueError(f"marker {name!r} has scale {scale.tolist()}: each must be in (0, {MAX_OBSTACLE_SIZE}] m")
        if not abs(np.linalg.norm(quat) - 1.0) < 1e-3:
            raise ValueError(f"marker {name!r} orientation {quat.tolist()} is not a unit quaternion")
        if m.type == Marker.CUBE:
            shape, size = "box", tuple(scale / 2)
        elif m.type == Marker.CYLINDER:
            shape, size = "cylinder", (scale[0] / 2, scale[2])
        else:
            shape, size = "sphere", (scale[0] / 2,)
        out.append(Obstacle(name, shape, tuple(float(v) for v in size), tuple(float(v) for v in position),
                            tuple(float(v) for v in quat / np.linalg.norm(quat))))
    return out


def _finite(values: Sequence[float], what: str) -> np.ndarray:
    out = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{what} has non-finite values {out.tolist()}")
    return out


def _xyz(v) -> tuple[float, float, float]:
    return v.x, v.y, v.z


def detected_object_msg(name: str, position: Sequence[float], extent: Sequence[float], color: str | None,
                        kind: str = "", attributes: dict[str, str] | None = None, mark: int = -1,
                        axis: Sequence[float] | None = None, score: float = 1.0) -> gm.DetectedObject:
    """A DetectedObject (base frame, m); ``axis`` None is sent as zero (unknown)."""
    o = gm.DetectedObject(name=name, mark_id=int(mark), kind=kind, color=color or "", score=float(score),
                          attributes=[KeyValue(key=k, value=v) for k, v in sorted((attributes or {}).items())])
    o.position.x, o.position.y, o.position.z = (float(v) for v in position)
    o.extent.x, o.extent.y, o.extent.z = (float(v) for v in extent)
    if axis is not None:
        o.axis.x, o.axis.y, o.axis.z = (float(v) for v in axis)
    return o


def ground_truth_from_msg(msg: gm.SceneContext) -> tuple[core.GroundTruthObject, ...]:
    """The simulator's ground truth (the sim bridge's ~/ground_truth) as core data; ValueError
    on non-finite or negative values."""
    out = []
    for o in msg.objects:
        position = _finite(_xyz(o.position), f"ground truth {o.name!r} position")
        extent = _finite(_xyz(o.extent), f"ground truth {o.name!r} extent")
        if np.any(extent < 0):
            raise ValueError(f"ground truth {o.name!r} has a negative extent {extent.tolist()}")
        attributes = {kv.key: kv.value for kv in o.attributes}
        if o.kind:
            attributes["kind"] = o.kind
        out.append(core.GroundTruthObject(o.name, tuple(position), tuple(extent), o.color or None,
                                          attributes=attributes))
    return tuple(out)


def context_to_msg(context: core.SceneContext, instruction: str, header: Header) -> gm.SceneContext:
    return gm.SceneContext(header=header, instruction=instruction, table_height=float(context.table_height), objects=[
        detected_object_msg(o.name, o.position, o.extent, o.color, o.kind, dict(o.attributes), o.mark, o.axis)
        for o in context.objects])


def context_from_msg(msg: gm.SceneContext) -> core.SceneContext:
    """The core scene context of a message; ValueError on non-finite values or repeated names."""
    objects = []
    for o in msg.objects:
        axis = _finite(_xyz(o.axis), f"object {o.name!r} axis")
        objects.append(core.SceneObject(
            name=o.name, mark=o.mark_id, kind=o.kind or o.name, position=_finite(_xyz(o.position), f"object {o.name!r}"),
            extent=_finite(_xyz(o.extent), f"object {o.name!r} extent"), color=o.color or None,
            attributes={kv.key: kv.value for kv in o.attributes}, axis=axis if np.any(axis) else None))
    return core.SceneContext(tuple(objects), table_height=float(_finite([msg.table_height], "table_height")[0]),
                             source="message")


def sub_goal_to_msg(goal: core.SubGoal) -> gm.SubGoal:
    out = gm.SubGoal(gripper_open_initial=float(goal.gripper_before), gripper_open_target=float(goal.gripper_at),
                     text=goal.text, action=goal.action, object=goal.object, reference=goal.reference or "",
                     holding_after=bool(goal.holding_after))
    out.position.x, out.position.y, out.position.z = (float(v) for v in goal.position)
    return out


def sub_goal_from_msg(msg: gm.SubGoal) -> core.SubGoal:
    """ValueError on a non-finite position or an openness outside 0..1."""
    opens = _finite([msg.gripper_open_initial, msg.gripper_open_target], "sub-goal gripper openness")
    if np.any(opens < 0) or np.any(opens > 1):
        raise ValueError(f"sub-goal gripper openness {opens.tolist()} outside 0..1")
    return core.SubGoal(_finite(_xyz(msg.position), "sub-goal position"), float(opens[0]), float(opens[1]), msg.text,
                        msg.object, msg.reference or None, msg.action, bool(msg.holding_after))


def gravmap_to_cloud(gravmap: np.ndarray, header: Header) -> PointCloud2:
    """A PointCloud2 with float32 fields x, y, z (base frame, m), cost, gripper of an (N, 5) GravMap."""
    data = np.ascontiguousarray(gravmap, dtype="<f4")
    if data.ndim != 2 or data.shape[1] != len(COLUMNS):  # else the cloud's fields would not describe its data
        raise ValueError(f"a GravMap is (N, {len(COLUMNS)}) {list(COLUMNS)}, got shape {data.shape}")
    fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1) for i, n in enumerate(COLUMNS)]
    return PointCloud2(header=header, height=1, width=len(data), fields=fields, is_bigendian=False,
                       point_step=4 * len(COLUMNS), row_step=4 * len(COLUMNS) * len(data), is_dense=True,
                       data=data.tobytes())


def cloud_to_gravmap(msg: PointCloud2) -> np.ndarray:
    """(N, 5) float32 of a PointCloud2 written by gravmap_to_cloud."""
    names = [f.name for f in msg.fields]
    if names != list(COLUMNS) or msg.point_step != 4 * len(COLUMNS) or msg.is_bigendian:
        raise ValueError(f"expected little-endian float32 fields {list(COLUMNS)}, got {names}")
    if len(msg.data) != msg.point_step * msg.width * msg.height:
        raise ValueError(f"cloud data has {len(msg.data)} bytes, expected {msg.point_step * msg.width * msg.height}")
    return np.frombuffer(bytes(msg.data), dtype="<f4").reshape(-1, len(COLUMNS)).astype(np.float32)


def context_markers(msg: gm.SceneContext) -> MarkerArray:
    """A box and a text label per context object, for RViz (ns "context")."""
    out = MarkerArray(markers=[Marker(header=msg.header, action=Marker.DELETEALL)])
    for i, o in enumerate(msg.objects):
        box = Marker(header=msg.header, ns="context", id=2 * i, type=Marker.CUBE, action=Marker.ADD)
        box.pose.position.x, box.pose.position.y, box.pose.position.z = _xyz(o.position)
        box.pose.orientation.w = 1.0
        box.scale.x, box.scale.y, box.scale.z = (max(v, 0.005) for v in _xyz(o.extent))
        box.color.r, box.color.g, box.color.b, box.color.a = 0.1, 0.8, 0.2, 0.5
        label = Marker(header=msg.header, ns="context_labels", id=2 * i + 1, type=Marker.TEXT_VIEW_FACING,
                       action=Marker.ADD, text=f"[{o.mark_id}] {o.name}")
        label.pose.position.x, label.pose.position.y = o.position.x, o.position.y
        label.pose.position.z = o.position.z + o.extent.z / 2 + 0.03
        label.pose.orientation.w = 1.0
        label.scale.z = 0.03
        label.color.r, label.color.g, label.color.b, label.color.a = 1.0, 1.0, 1.0, 1.0
        out.markers += [box, label]
    return out
