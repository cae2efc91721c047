"""The workspace: the box of the base frame that the policy sees and the arm may reach."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class WorkspaceBounds:
    """Axis-aligned bounds in the robot base frame, metres. The table top is z = 0."""

    lower: tuple[float, float, float] = (0.0, -0.5, -0.02)
    upper: tuple[float, float, float] = (1.0, 0.5, 0.98)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask (...,) of points (..., 3) inside the bounds (a NaN point is not)."""
        p = np.asarray(points)
        # Axis by axis: ten times faster than (..., 3) comparisons reduced over the last axis.
        inside = (p[..., 0] >= self.lower[0]) & (p[..., 0] <= self.upper[0])
        for i in (1, 2):
            inside &= (p[..., i] >= self.lower[i]) & (p[..., i] <= self.upper[i])
        return inside


WORKSPACE = WorkspaceBounds()
# (2,) m, base frame: the middle of the table area where the task suite lays objects out. A
# tower without a stacking zone grows on the block nearest it (the planner and the experts).
TABLE_MIDDLE_XY = (0.45, 0.0)
