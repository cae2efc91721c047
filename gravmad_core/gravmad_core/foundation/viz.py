"""Pictures of the pipeline: sub-goals and context objects drawn on a camera image."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from .context import CameraView, Plan, SceneContext

_OPEN = (40, 200, 60)  # rgb: gripper open at the sub-goal
_CLOSED = (230, 40, 40)  # rgb: gripper closed at the sub-goal


def project(view: CameraView, points: np.ndarray) -> np.ndarray:
    """(N, 2) pixel coordinates (u, v) of base-frame points (N, 3); NaN behind the camera."""
    T_cam_base = np.linalg.inv(view.T_base_cam)
    cam = np.asarray(points, dtype=float) @ T_cam_base[:3, :3].T + T_cam_base[:3, 3]
    uv = cam @ view.K.T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = uv[:, :2] / uv[:, 2:3]
    uv[cam[:, 2] <= 1e-6] = np.nan
    return uv


def _label(img: np.ndarray, text: str, x: int, y: int, scale: float, color: Sequence[int]) -> None:
    (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    cv2.rectangle(img, (x - 1, y - th - 2), (x + tw + 1, y + 2), (0, 0, 0), -1)
    cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, tuple(int(c) for c in color), 1, cv2.LINE_AA)


def draw_context(view: CameraView, context: SceneContext) -> np.ndarray:
    """The view (H, W, 3) uint8 with each context object's mark number at its centre."""
    img = view.rgb.copy()
    scale = max(0.3, img.shape[0] / 640)
    uv = project(view, np.array([o.position for o in context.objects]).reshape(-1, 3))
    for o, (u, v) in zip(context.objects, uv):
        if np.isfinite(u) and np.isfinite(v):
            cv2.circle(img, (int(u), int(v)), 2, (255, 255, 0), -1)
            _label(img, str(o.mark), int(u) + 3, int(v) - 3, scale, (255, 255, 255))
    return img


def draw_subgoals(view: CameraView, plan: Plan) -> np.ndarray:
    """The view (H, W, 3) uint8 with the plan's sub-goals: numbered dots in order, green
    where the gripper is open at the sub-goal, red where it is closed, joined by lines."""
    img = view.rgb.copy()
    if not plan.subgoals:
        return img
    scale = max(0.3, img.shape[0] / 640)
    uv = project(view, np.array([g.position for g in plan.subgoals]))
    finite = [(int(u), int(v)) if np.isfinite(u) and np.isfinite(v) else None for u, v in uv]
    for a, b in zip(finite, finite[1:]):
        if a is not None and b is not None:
            cv2.line(img, a, b, (255, 255, 255), 1, cv2.LINE_AA)
    for i, (g, p) in enumerate(zip(plan.subgoals, finite)):
        if p is None:
            continue
        color = _OPEN if g.gripper_at >= 0.5 else _CLOSED
        cv2.circle(img, p, max(3, img.shape[0] // 80), color, -1, cv2.LINE_AA)
        _label(img, str(i + 1), p[0] + 4, p[1] - 4, scale, color)
    return img
