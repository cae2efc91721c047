"""The planning scene from perception: a point cloud becomes box obstacles, minus the robot.

All in the robot base frame (REP-103), metres. The executor node builds its collision scene
with these functions from the camera's point cloud, or filters the simulator's ground truth
the same way.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pybullet
from scipy.spatial.transform import Rotation

from gravmad_core.geometry.workspace import WORKSPACE, WorkspaceBounds
from gravmad_core.motion.collision import CollisionChecker, Obstacle
from gravmad_core.motion.panda import ARM_DOF, FINGER_JOINTS, panda_urdf_path

# The hand body sits this far behind the grasp target along the approach axis (hand z).
_HAND_DEPTH = 0.11  # m


@dataclass(frozen=True)
class SceneConfig:
    """How a cloud becomes obstacles.

    voxel_size: edge of the occupancy grid cells, m; a box covers whole cells.
    min_points: points a cell needs to count as occupied (drops isolated noise).
    robot_padding: points this close to a robot link's bounding box are the robot, m.
    target_clearance: radius around the grasp target and the hand at the target that is
        cleared, so the object being grasped or touched does not block its own keypose, m.
    table_top_z, table_clearance: points below table_top_z + table_clearance are the table,
        which is one known box instead (table_half_extents, table_center), m.
    """

    voxel_size: float = 0.02
    min_points: int = 3
    robot_padding: float = 0.03
    target_clearance: float = 0.05
    table_top_z: float = 0.0
    table_clearance: float = 0.01
    table_half_extents: tuple[float, float, float] = (0.75, 0.8, 0.025)
    table_center: tuple[float, float, float] = (0.45, 0.0, -0.025)
    bounds: WorkspaceBounds = WORKSPACE

    def __post_init__(self) -> None:
        for name in ("voxel_size", "robot_padding", "target_clearance", "table_clearance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SceneConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.min_points < 1:
            raise ValueError(f"SceneConfig.min_points must be >= 1, got {self.min_points}")

    def table(self) -> Obstacle:
        return Obstacle("table", "box", self.table_half_extents, self.table_center)


def voxel_boxes(points: np.ndarray, voxel_size: float, bounds: WorkspaceBounds = WORKSPACE,
                min_points: int = 1, prefix: str = "voxel") -> list[Obstacle]:
    """Box obstacles covering the occupied cells of a grid over ``bounds``.

    points: (N, 3) base frame, m (NaN rows and rows outside the bounds are ignored).
    Neighbouring cells are merged greedily (runs along x, then equal runs along y, then z),
    so a table-sized surface costs a handful of boxes, not thousands: the checker's cost grows
    with the number of bodies.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    pts = pts[bounds.contains(pts)]
    lower = np.asarray(bounds.lower, dtype=float)
    dims = np.maximum(np.ceil((np.asarray(bounds.upper) - lower) / voxel_size).astype(int), 1)
    if len(pts) == 0:
        return []
    idx = np.minimum(((pts - lower) / voxel_size).astype(int), dims - 1)
    cells, counts = np.unique(idx, axis=0, return_counts=True)
    cells = cells[counts >= min_points]
    occupied = np.zeros(dims, dtype=bool)
    occupied[tuple(cells.T)] = True

    # Runs along x per (y, z) line: (x0, x1) half-open.
    runs: dict[tuple[int, int, int], list[int]] = defaultdict(list)  # (x0, x1, z) -> ys
    for y, z in sorted({(int(c[1]), int(c[2])) for c in cells}):
        line = np.concatenate([[False], occupied[:, y, z], [False]]).astype(np.int8)
        edges = np.flatnonzero(np.diff(line))
        for x0, x1 in zip(edges[::2], edges[1::2]):
            runs[(int(x0), int(x1), z)].append(y)
    slabs: dict[tuple[int, int, int, int], list[int]] = defaultdict(list)  # (x0, x1, y0, y1) -> zs
    for (x0, x1, z), ys in runs.items():
        for y0, y1 in _consecutive(ys):
            slabs[(x0, x1, y0, y1)].append(z)
    boxes: list[Obstacle] = []
    for (x0, x1, y0, y1), zs in sorted(slabs.items()):
        for z0, z1 in _consecutive(zs):
            lo = lower + voxel_size * np.array([x0, y0, z0])
            hi = lower + voxel_size * np.array([x1, y1, z1])
            boxes.append(Obstacle(f"{prefix}{len(boxes)}", "box", tuple((hi - lo) / 2), tuple((hi + lo) / 2)))
    return boxes


def _consecutive(values: Iterable[int]) -> list[tuple[int, int]]:
    """Sorted integers as half-open runs of consecutive values: [1, 2, 3, 7] -> [(1, 4), (7, 8)]."""
    out: list[tuple[int, int]] = []
    for v in sorted(values):
        if out and out[-1][1] == v:
            out[-1] = (out[-1][0], v + 1)
        else:
            out.append((v, v + 1))
    return out


def obstacle_aabb(o: Obstacle) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds (lower (3,), upper (3,)) of an obstacle, base frame, m."""
    half = {"box": o.size, "cylinder": (o.size[0], o.size[0], o.size[1] / 2), "sphere": (o.size[0],) * 3}[o.shape]
    extent = np.abs(Rotation.from_quat(o.orientation).as_matrix()) @ np.asarray(half, dtype=float)
    centre = np.asarray(o.position, dtype=float)
    return centre - extent, centre + extent


def target_region(position: np.ndarray, orientation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The segment (start (3,), end (3,)) from the grasp target back to the hand at a keypose."""
    approach = Rotation.from_quat(orientation).as_matrix()[:, 2]  # hand z, towards the target
    position = np.asarray(position, dtype=float)
    return position, position - _HAND_DEPTH * approach


def near_segment(points: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    """Mask (N,) of points (N, 3) within ``radius`` m of the segment a-b."""
    ab = b - a
    u = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + u[:, None] * ab), axis=1) <= radius


class RobotShape:
    """Bounding boxes of the Panda's links at a configuration, in a PyBullet client of its own."""

    def __init__(self) -> None:
        self._cid = pybullet.connect(pybullet.DIRECT)
        self._robot = pybullet.loadURDF(panda_urdf_path(), useFixedBase=True, physicsClientId=self._cid)
        n = pybullet.getNumJoints(self._robot, physicsClientId=self._cid)
        self._links = [k for k in range(n) if pybullet.getCollisionShapeData(self._robot, k, physicsClientId=self._cid)]

    def link_aabbs(self, q: np.ndarray, finger_width: float) -> np.ndarray:
        """(L, 2, 3) lower/upper corners of every moving link with geometry, m."""
        c, r = self._cid, self._robot
        for j, v in enumerate(np.asarray(q, dtype=float)[:ARM_DOF]):
            pybullet.resetJointState(r, j, float(v), physicsClientId=c)
        for j in FINGER_JOINTS:
            pybullet.resetJointState(r, j, float(finger_width), physicsClientId=c)
        return np.array([pybullet.getAABB(r, k, physicsClientId=c) for k in self._links])

    def close(self) -> None:
        if pybullet.isConnected(self._cid):
            pybullet.disconnect(self._cid)


def _in_boxes(points: np.ndarray, boxes: np.ndarray, padding: float) -> np.ndarray:
    lo, hi = boxes[:, 0] - padding, boxes[:, 1] + padding  # (L, 3)
    inside = (points[:, None, :] >= lo[None]) & (points[:, None, :] <= hi[None])
    return np.any(np.all(inside, axis=2), axis=1)


def scene_from_points(points: np.ndarray, robot_boxes: np.ndarray, target: tuple[np.ndarray, np.ndarray],
                      config: SceneConfig = SceneConfig()) -> list[Obstacle]:
    """Obstacles from a cloud (N, 3) in the base frame: the table box plus merged voxels.

    Dropped before voxelising: non-finite points, points outside the workspace, the table
    surface, the robot (within robot_padding of ``robot_boxes`` (L, 2, 3) from
    RobotShape.link_aabbs at the current state) and the region around the ``target`` segment
    (target_region) where the gripper must go.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    pts = pts[config.bounds.contains(pts) & (pts[:, 2] > config.table_top_z + config.table_clearance)]
    if len(pts):
        pts = pts[~_in_boxes(pts, robot_boxes, config.robot_padding)]
        pts = pts[~near_segment(pts, target[0], target[1], config.target_clearance)]
    return [config.table(), *voxel_boxes(pts, config.voxel_size, config.bounds, config.min_points)]


class GroundTruthScene(NamedTuple):
    """The obstacles to plan around and those left out because the arm touches them now."""

    obstacles: list[Obstacle]
    touched: list[Obstacle]


def ground_truth_scene(obstacles: Sequence[Obstacle], checker: CollisionChecker, q_now: np.ndarray, finger_width: float,
                       target: tuple[np.ndarray, np.ndarray], held: Sequence[Obstacle] = (),
                       config: SceneConfig = SceneConfig()) -> GroundTruthScene:
    """Exact obstacles for a plan from ``q_now`` (7,) rad: those reaching into the target region
    dropped, and those the arm or the ``held`` object touch now (within the checker's margin:
    what it pushes, what the held object stands on) set apart as ``touched``, not every obstacle
    near a link's bounding box (a cabinet's upper drawer above the hand that reaches into the
    lower one stays)."""
    a, b = target
    samples = a + np.linspace(0.0, 1.0, 12)[:, None] * (b - a)
    candidates = []
    for o in obstacles:
        lo, hi = obstacle_aabb(o)
        # The nearest point of the AABB to the target segment, sampled along the segment.
        if o.name == "table" or np.linalg.norm(samples - np.clip(samples, lo, hi), axis=1).min() > config.target_clearance:
            candidates.append(o)
    checker.set_obstacles(candidates)
    checker.set_gripper(finger_width)
    if held:
        checker.attach(held, q_now)
    touching = checker.touching(q_now)
    checker.detach()
    apart = [o.name != "table" and o.name in touching for o in candidates]
    return GroundTruthScene([o for o, t in zip(candidates, apart) if not t], [o for o, t in zip(candidates, apart) if t])
