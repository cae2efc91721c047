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
        """Boolean mask (...,) of points (..., 3) inside the bounds."""
        p = np.asarray(points)
        return np.all((p >= np.asarray(self.lower)) & (p <= np.asarray(self.upper)), axis=-1)


WORKSPACE = WorkspaceBounds()
# (2,) m, base frame: the middle of the table area where the task suite lays objects out. A
# tower without a stacking zone grows on the block nearest it (the planner and the experts).
TABLE_MIDDLE_XY = (0.45, 0.0)
