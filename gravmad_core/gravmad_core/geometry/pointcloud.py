"""Back-projection of aligned depth images to point clouds in the robot base frame."""

from __future__ import annotations

import numpy as np


def intrinsics_from_fov(width: int, height: int, vertical_fov_deg: float) -> np.ndarray:
    """Pinhole matrix K (3, 3) of a camera with square pixels and a vertical field of view.

    Pixel centres sit at integer coordinates (the OpenCV / RealSense convention).
    """
    fy = (height / 2.0) / np.tan(np.deg2rad(vertical_fov_deg) / 2.0)
    return np.array(
        [[fy, 0.0, width / 2.0 - 0.5], [0.0, fy, height / 2.0 - 0.5], [0.0, 0.0, 1.0]]
    )


def depth_to_points(depth: np.ndarray, K: np.ndarray, T_base_cam: np.ndarray) -> np.ndarray:
    """Back-project a z-depth image into the base frame.

    depth: (H, W) metres along the optical axis; 0 or non-finite = no return.
    K: (3, 3) intrinsics; T_base_cam: (4, 4) pose of the camera optical frame
    (z forward, x right, y down) in the base frame.
    Returns (H, W, 3) points in metres; pixels without depth are NaN.
    """
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    z = depth.astype(np.float64)
    x = (u - K[0, 2]) * z / K[0, 0]
    y = (v - K[1, 2]) * z / K[1, 1]
    cam = np.stack([x, y, z], axis=-1)
    points = cam @ T_base_cam[:3, :3].T + T_base_cam[:3, 3]
    points[~(np.isfinite(z) & (z > 0))] = np.nan
    return points
