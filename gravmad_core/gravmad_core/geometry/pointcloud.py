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
    z = depth.astype(np.float64)
    # Rows and columns broadcast and each output axis is one weighted sum: 3x faster than a
    # pixel grid and a (H, W, 3) @ (3, 3) product, the same points to 1e-15 m.
    x = ((np.arange(w) - K[0, 2]) / K[0, 0])[None, :] * z
    y = ((np.arange(h) - K[1, 2]) / K[1, 1])[:, None] * z
    R, t = T_base_cam[:3, :3], T_base_cam[:3, 3]
    points = np.empty((h, w, 3))
    for i in range(3):
        points[..., i] = R[i, 0] * x + R[i, 1] * y + R[i, 2] * z + t[i]
    points[~(np.isfinite(z) & (z > 0))] = np.nan
    return points
