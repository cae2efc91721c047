"""VoxPoser (Huang et al., CoRL 2023) as an episode policy port: no learned model.

Per sub-goal, VoxPoser composes value maps over a voxel grid of the workspace (an affordance
map that pulls towards the target, an avoidance map that pushes away from the scene's
occupancy, a gripper map), searches a path through the composed cost map greedily (each step
to the neighbouring voxel of lowest cost), smooths it and subsamples it into waypoints that
the motion planner executes. Here the maps are Algorithm 1's full-resolution cost and gripper
maps (`gravmap.reference.reference_maps`: GravMAD's GravMaps are adapted from exactly these
maps) on the sub-goal that the detector/planner/composer gives (the `som` detector = VoxPoser,
`manual` = VoxPoser (Manual), as the paper's baselines). It replans from the arm's pose at
every call, as VoxPoser's closed loop does, and returns the next waypoint.

What VoxPoser's LLM would add and this port has not: a rotation map. Without one VoxPoser keeps
the hand's current orientation, and so does this port.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.signal import savgol_filter

from ..data.dataset import scene_points
from ..geometry.workspace import WORKSPACE, WorkspaceBounds
from ..gravmap.config import GravMapConfig, check_subgoal, scene_voxels, target_voxel, voxel_to_world, world_to_voxel
from ..gravmap.reference import reference_maps
from ..model.inference import PredictedKeypose

if TYPE_CHECKING:
    from ..episode import RobotState
    from ..foundation.context import CameraView, SubGoal

# The 26 neighbours of a voxel.
_NEIGHBOURS = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                        if (i, j, k) != (0, 0, 0)])


@dataclass(frozen=True)
class VoxPoserConfig:
    """The value maps' grid and weights (Algorithm 1's, offsets off), the search and the waypoints.

    waypoint_spacing_m: the next waypoint lies this far along the path from the hand (the last
    is the target); smoothing_window: voxels of the Savitzky-Golay filter over the path.
    """

    maps: GravMapConfig = field(default_factory=lambda: GravMapConfig(offset_range=0))
    waypoint_spacing_m: float = 0.12
    smoothing_window: int = 9
    max_path_voxels: int = 500

    def __post_init__(self) -> None:
        if not (self.waypoint_spacing_m > 0 and self.smoothing_window >= 1 and self.max_path_voxels >= 1):
            raise ValueError("waypoint_spacing_m, smoothing_window and max_path_voxels must be positive")


def greedy_path(cost: np.ndarray, start: np.ndarray, target: np.ndarray, max_steps: int) -> np.ndarray:
    """(n, 3) int voxels from `start` towards `target` over a cost grid (S, S, S): each step to
    the neighbour of lowest cost while that is lower than here, the target appended where the
    descent stops short of it (a local minimum: the motion planner still checks the move)."""
    size = np.array(cost.shape)
    here = np.clip(np.asarray(start, dtype=np.int64), 0, size - 1)
    target = np.asarray(target, dtype=np.int64)
    path = [here]
    for _ in range(max_steps):
        if np.array_equal(here, target):
            break
        around = here + _NEIGHBOURS
        around = around[np.all((around >= 0) & (around < size), axis=1)]
        best = around[np.argmin(cost[tuple(around.T)])]
        if cost[tuple(best)] >= cost[tuple(here)]:
            break
        here = best
        path.append(here)
    if not np.array_equal(path[-1], target):
        path.append(target)
    return np.array(path)


def smooth(path: np.ndarray, window: int) -> np.ndarray:
    """(n, 3) the path smoothed by a Savitzky-Golay filter (cubic), its two ends kept."""
    window = min(window, len(path) if len(path) % 2 else len(path) - 1)
    if window < 5:
        return path.astype(np.float64)
    out = savgol_filter(path.astype(np.float64), window, 3, axis=0)
    out[0], out[-1] = path[0], path[-1]
    return out


class VoxPoserPolicy:
    """VoxPoser over the episode loop's ports (gravmad_core.episode.Policy): `reset`, `next_keypose`."""

    name = "voxposer"

    def __init__(self, config: VoxPoserConfig = VoxPoserConfig(), bounds: WorkspaceBounds = WORKSPACE) -> None:
        self.config, self.bounds = config, bounds

    def describe(self) -> dict:
        """What an evaluation journal keeps of this system (its settings)."""
        return {"name": self.name, "config": asdict(self.config)}

    def reset(self, seed: int) -> None:
        """VoxPoser draws nothing at random: the same observation gives the same waypoint."""

    def next_keypose(self, view: CameraView, robot: RobotState, instruction: str, goal: SubGoal) -> PredictedKeypose:
        points, _ = scene_points(view.rgb, view.depth, view.K, view.T_base_cam, self.bounds)
        return self.waypoint(points, robot, goal)

    def waypoint(self, points: np.ndarray, robot: RobotState, goal: SubGoal) -> PredictedKeypose:
        """The next waypoint towards the sub-goal through the value maps of the scene `points` (N, 3).
        ValueError (GravMapError) on a sub-goal outside the workspace or an empty scene."""
        cfg = self.config.maps
        check_subgoal(goal.position, goal.gripper_at, goal.gripper_before, self.bounds)
        occupied = scene_voxels(points, self.bounds, cfg)
        target = target_voxel(goal.position, self.bounds, cfg, rng=None)
        cost, gripper = reference_maps(occupied, target, goal.gripper_at, goal.gripper_before, cfg)
        start = world_to_voxel(np.asarray(robot.ee_position, dtype=np.float64), self.bounds, cfg)
        path = smooth(greedy_path(cost, start, target, self.config.max_path_voxels), self.config.smoothing_window)
        metres = voxel_to_world(path, self.bounds, cfg)
        along = np.linalg.norm(metres - np.asarray(robot.ee_position), axis=1)
        ahead = np.flatnonzero(along >= self.config.waypoint_spacing_m)
        k = int(ahead[0]) if len(ahead) else len(path) - 1
        cell = np.clip(np.round(path[k]).astype(np.int64), 0, cfg.map_size - 1)
        # The gripper map: the sub-goal's openness within its radius of the target, the one before elsewhere.
        quat = np.asarray(robot.ee_quat_xyzw, dtype=np.float64)
        return PredictedKeypose(metres[k], quat, float(gripper[tuple(cell)]))
