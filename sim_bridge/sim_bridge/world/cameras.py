"""Simulated RGB-D cameras: the RLBench set-up (front, left/right shoulder, wrist) in PyBullet.

Poses are of the camera optical frame (z forward, x right, y down, REP-103) in the robot
base frame. Depth is z-depth in metres, like a RealSense aligned depth image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from gravmad_core.geometry.pointcloud import depth_to_points, intrinsics_from_fov

# OpenGL camera axes (x right, y up, looking along -z) -> optical axes (x right, y down, z forward).
_GL_TO_OPTICAL = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class CameraSpec:
    """A camera fixed in the base frame (eye/target/up) or mounted on a robot link."""

    name: str
    width: int = 256
    height: int = 256
    fov_deg: float = 55.0
    near: float = 0.1
    far: float = 3.0
    eye: tuple[float, float, float] = (0.0, 0.0, 1.0)
    target: tuple[float, float, float] = (0.5, 0.0, 0.0)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    mount_link: int | None = None
    mount_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def K(self) -> np.ndarray:
        """Pinhole intrinsics (3, 3) of the rendered images, pixel centres at integer coordinates.

        The tiny renderer samples pixel (row, col) half a pixel right of and above the
        ideal centre (measured against ray casts: depth error median 0.45 mm at 256 px).
        """
        K = intrinsics_from_fov(self.width, self.height, self.fov_deg)
        K[0, 2] += 0.5
        K[1, 2] -= 0.5
        return K


def _pose_from_look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Optical-frame pose (4, 4) of a camera at `eye` looking at `target`."""
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = eye
    return T


@dataclass
class CameraFrame:
    """One rendered frame: rgb (H, W, 3) uint8, depth (H, W) float32 metres, seg (H, W) int32."""

    rgb: np.ndarray
    depth: np.ndarray
    seg: np.ndarray
    K: np.ndarray
    T_base_cam: np.ndarray

    def points(self) -> np.ndarray:
        """(H, W, 3) points in the base frame; NaN where there is no depth."""
        return depth_to_points(self.depth, self.K, self.T_base_cam)


class Camera:
    """Renders a CameraSpec in a PyBullet client with the CPU tiny renderer."""

    def __init__(self, spec: CameraSpec, client: int, robot_id: int | None = None) -> None:
        self.spec = spec
        self._client = client
        self._robot_id = robot_id
        self._projection = p.computeProjectionMatrixFOV(
            spec.fov_deg, spec.width / spec.height, spec.near, spec.far
        )
        self._fixed_pose = (
            None
            if spec.mount_link is not None
            else _pose_from_look_at(
                np.asarray(spec.eye, float), np.asarray(spec.target, float), np.asarray(spec.up, float)
            )
        )

    def pose(self) -> np.ndarray:
        """Optical-frame pose (4, 4) in the base frame, now."""
        if self._fixed_pose is not None:
            return self._fixed_pose
        state = p.getLinkState(
            self._robot_id, self.spec.mount_link, computeForwardKinematics=True,
            physicsClientId=self._client,
        )
        T = np.eye(4)
        # A wrist camera looks along the hand's approach axis (its z), x along the hand's x.
        T[:3, :3] = Rotation.from_quat(state[5]).as_matrix()
        T[:3, 3] = np.asarray(state[4]) + T[:3, :3] @ np.asarray(self.spec.mount_offset)
        return T

    def render(self) -> CameraFrame:
        """Render RGB, depth (metres) and segmentation (body | (link + 1) << 24)."""
        s = self.spec
        T = self.pose()
        R_gl = T[:3, :3] @ _GL_TO_OPTICAL
        view_T = np.eye(4)
        view_T[:3, :3] = R_gl.T
        view_T[:3, 3] = -R_gl.T @ T[:3, 3]
        _, _, rgba, depth_buffer, seg = p.getCameraImage(
            s.width, s.height,
            viewMatrix=view_T.T.reshape(-1).tolist(),
            projectionMatrix=self._projection,
            shadow=0,
            renderer=p.ER_TINY_RENDERER,
            flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
            physicsClientId=self._client,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(s.height, s.width, 4)
        d = np.asarray(depth_buffer, dtype=np.float64).reshape(s.height, s.width)
        depth = (s.far * s.near / (s.far - (s.far - s.near) * d)).astype(np.float32)
        seg = np.asarray(seg, dtype=np.int32).reshape(s.height, s.width)
        depth[seg < 0] = 0.0  # background: no return, as a depth sensor reports it
        return CameraFrame(rgba[..., :3].copy(), depth, seg, s.K, T)


def default_camera_specs(image_size: int = 256) -> dict[str, CameraSpec]:
    """The four cameras of the paper's RLBench set-up, placed around our table.

    The robot base is the origin, the table top z = 0, the workspace in front (+x).
    """
    size = dict(width=image_size, height=image_size)
    return {
        "front": CameraSpec("front", eye=(1.15, 0.0, 0.8), target=(0.38, 0.0, 0.05), fov_deg=55.0, **size),
        "left_shoulder": CameraSpec(
            "left_shoulder", eye=(-0.1, 0.55, 0.75), target=(0.5, -0.05, 0.0), fov_deg=55.0, **size
        ),
        "right_shoulder": CameraSpec(
            "right_shoulder", eye=(-0.1, -0.55, 0.75), target=(0.5, 0.05, 0.0), fov_deg=55.0, **size
        ),
        "wrist": CameraSpec(
            "wrist", mount_link=8, mount_offset=(0.05, 0.0, 0.04), fov_deg=70.0, near=0.02, far=2.0, **size
        ),
    }
