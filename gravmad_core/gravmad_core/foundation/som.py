"""Set-of-Mark on RGB-D: a class-agnostic segmenter fused over several cameras.

No SAM weights can be had here, so the segmenter is geometric and photometric:
1. back-project every camera into the base frame (depth_to_points) and keep the points in
   the workspace, minus the robot's own links (boxes from its joint positions);
2. fit the table plane (seeded RANSAC); a point is foreground when it stands above the
   plane, or lies on it in a colour unlike the table's (flat targets);
3. voxelize the fused foreground (5 mm), splitting each voxel by the chromaticity of its
   points, and join neighbouring units in the same or adjacent chromaticity bins whatever
   their brightness within a ratio (the lit top and the shaded side of one object, a
   button's cap and its darker housing), then take connected components;
4. each component with enough voxels is a mark, numbered in a fixed order, lifted to 3D:
   AABB centre and size, the colour of its top surface, its horizontal long axis;
5. every pixel knows its mark, so the numbered marks can be drawn on each image.
Fusing the views is what the paper names as its Detector's missing piece: an object
hidden from one camera is seen by another, and one mark spans all views.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import pybullet
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from gravmad_core.geometry.workspace import WORKSPACE
from gravmad_core.motion.panda import ARM_DOF, FINGER_JOINTS, FINGER_MAX, panda_urdf_path

from .context import CameraView
from .vocabulary import nearest_color


@dataclass(frozen=True)
class SomConfig:
    """Segmenter parameters (metres; colours as rgb in 0..1)."""

    voxel: float = 0.005
    plane_threshold: float = 0.004  # RANSAC inlier distance
    plane_iterations: int = 200
    plane_samples: int = 4000
    above_table: float = 0.006  # points higher than this above the plane are off the table
    table_color_distance: float = 0.15  # on-plane points this far from the table's colour are objects
    chroma_bin: float = 0.02  # chromaticity bin; neighbouring voxels join in the same or adjacent bins
    brightness_ratio: float = 3.0  # ... and within this brightness ratio
    min_voxels: int = 6
    # Top faces render at this fraction of their albedo under the simulator's light
    # (measured: 0.93); 1.0 for a white-balanced camera.
    illumination: float = 0.93
    robot_margin: float = 0.02  # grown around each robot link's box
    seed: int = 0


@dataclass(frozen=True, eq=False)
class Mark:
    """One segment lifted to 3D (base frame, metres).

    position/extent: (3,) AABB centre and size of its points; rgb: (3,) its top surface's
    estimated albedo in 0..1, named `color`; axis: (3,) unit horizontal long axis; length
    and width: its footprint along and across that axis; points: (N, 3) float32 and their
    camera colours point_rgb: (N, 3) float32 in 0..1 (to re-measure a part of the mark).
    """

    mark: int
    position: np.ndarray
    extent: np.ndarray
    rgb: np.ndarray
    color: str
    axis: np.ndarray
    length: float
    width: float
    points: np.ndarray
    point_rgb: np.ndarray

    @property
    def lower(self) -> np.ndarray:
        return self.position - self.extent / 2

    @property
    def upper(self) -> np.ndarray:
        return self.position + self.extent / 2


@dataclass(frozen=True, eq=False)
class Segmentation:
    """Marks, a (H, W) int32 mark image per view (0 = none), and the table plane
    (n (3,), d: n.p + d = height above the table) with its height at the workspace centre."""

    marks: tuple[Mark, ...]
    labels: dict[str, np.ndarray]
    plane: np.ndarray
    table_height: float

    def mark(self, number: int) -> Mark:
        for m in self.marks:
            if m.mark == number:
                return m
        raise KeyError(f"no mark {number}; marks: {[m.mark for m in self.marks]}")


class RobotMask:
    """Boxes around the robot's links for given joint positions (own PyBullet client)."""

    def __init__(self) -> None:
        self._cid = pybullet.connect(pybullet.DIRECT)
        self._robot = pybullet.loadURDF(panda_urdf_path(), useFixedBase=True, physicsClientId=self._cid)
        self._links = list(range(-1, pybullet.getNumJoints(self._robot, physicsClientId=self._cid)))

    def boxes(self, q: np.ndarray, margin: float) -> np.ndarray:
        """(L, 2, 3) grown AABBs of the links at arm joint positions q (7,) rad, with the
        fingers' boxes for both open and closed (the finger state is not needed)."""
        pybullet.resetJointStatesMultiDof(self._robot, list(range(ARM_DOF)), [[float(v)] for v in q[:ARM_DOF]],
                                          physicsClientId=self._cid)
        boxes = []
        for width in (0.0, FINGER_MAX):
            for j in FINGER_JOINTS:
                pybullet.resetJointState(self._robot, j, width, physicsClientId=self._cid)
            boxes += [pybullet.getAABB(self._robot, link, physicsClientId=self._cid) for link in self._links]
        boxes = np.array(boxes)
        boxes[:, 0] -= margin
        boxes[:, 1] += margin
        return boxes


@functools.lru_cache(maxsize=1)
def _robot_mask() -> RobotMask:
    return RobotMask()


def _fit_table(points: np.ndarray, cfg: SomConfig) -> np.ndarray:
    """Plane (4,) [n, d] with n up (within 25 deg of +z), by seeded RANSAC + least squares."""
    rng = np.random.default_rng(cfg.seed)
    sample = points[rng.choice(len(points), min(cfg.plane_samples, len(points)), replace=False)]
    best, best_count = None, -1
    for _ in range(cfg.plane_iterations):
        a, b, c = sample[rng.choice(len(sample), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-9:
            continue
        n = n / norm
        if n[2] < 0:
            n = -n
        if n[2] < np.cos(np.deg2rad(25)):
            continue
        count = int(np.sum(np.abs(sample @ n - n @ a) < cfg.plane_threshold))
        if count > best_count:
            best, best_count = np.append(n, -n @ a), count
    if best is None:
        raise ValueError("no table plane found in the views")
    inliers = points[np.abs(points @ best[:3] + best[3]) < cfg.plane_threshold]
    centroid = inliers.mean(axis=0)
    n = np.linalg.svd(inliers - centroid, full_matrices=False)[2][-1]
    n = n if n[2] > 0 else -n
    return np.append(n, -n @ centroid)


def segment(views: Sequence[CameraView], joint_positions: np.ndarray | None = None,
            config: SomConfig = SomConfig()) -> Segmentation:
    """Segment the fused views into numbered marks (see the module docstring)."""
    if not views:
        raise ValueError("the som detector needs at least one camera view")
    cfg = config
    pts, rgbs, owners = [], [], []
    for k, v in enumerate(views):
        p = v.points().reshape(-1, 3)
        valid = np.isfinite(p).all(axis=1)
        valid[valid] = WORKSPACE.contains(p[valid])
        idx = np.flatnonzero(valid)
        pts.append(p[idx])
        rgbs.append(v.rgb.reshape(-1, 3)[idx].astype(np.float64) / 255.0)
        owners.append(np.stack([np.full(len(idx), k), idx], axis=1))
    points, rgb, owner = np.concatenate(pts), np.concatenate(rgbs), np.concatenate(owners)
    if joint_positions is not None:
        keep = np.ones(len(points), dtype=bool)
        for lo, hi in _robot_mask().boxes(np.asarray(joint_positions, float), cfg.robot_margin):
            keep &= ~np.all((points >= lo) & (points <= hi), axis=1)
        points, rgb, owner = points[keep], rgb[keep], owner[keep]
    if len(points) < 100:
        raise ValueError("too few points in the workspace to segment")
    plane = _fit_table(points, cfg)
    height = points @ plane[:3] + plane[3]
    on_plane = np.abs(height) <= cfg.above_table
    table_rgb = np.median(rgb[on_plane], axis=0)
    foreground = (height > cfg.above_table) | (on_plane & (np.linalg.norm(rgb - table_rgb, axis=1)
                                                           > cfg.table_color_distance))
    points, rgb, owner = points[foreground], rgb[foreground], owner[foreground]

    # Units: the points of one voxel in one chromaticity bin. Binning each point before
    # averaging keeps a voxel on the border of two objects from blending their colours
    # into a bridge between them.
    lower = np.asarray(WORKSPACE.lower)
    cells = np.floor((points - lower) / cfg.voxel).astype(np.int64)
    dims = np.ceil((np.asarray(WORKSPACE.upper) - lower) / cfg.voxel).astype(np.int64) + 2
    brightness = rgb.sum(axis=1) + 0.03
    # Chromaticity with a small floor, so that black and dark grey read as neutral.
    chroma = (rgb[:, :2] + 0.01) / brightness[:, None]
    nbins = int(np.ceil(1.0 / cfg.chroma_bin)) + 2
    bins = np.floor(chroma / cfg.chroma_bin).astype(np.int64) + 1
    cell_key = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    key = (cell_key * nbins + bins[:, 0]) * nbins + bins[:, 1]
    unit_keys, unit_of = np.unique(key, return_inverse=True)
    nu = len(unit_keys)
    counts = np.bincount(unit_of, minlength=nu)
    unit_brightness = np.bincount(unit_of, brightness, nu) / counts
    rows, cols = [], []
    cell_steps = [(dx * dims[1] + dy) * dims[2] + dz for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)]
    bin_steps = [bx * nbins + by for bx in (-1, 0, 1) for by in (-1, 0, 1)]
    for cs in cell_steps:
        for bs in bin_steps:
            step = cs * nbins * nbins + bs
            if step <= 0:
                continue  # each unordered pair once
            nkey = unit_keys + step
            j = np.searchsorted(unit_keys, nkey)
            j[j >= nu] = 0
            hit = unit_keys[j] == nkey
            a, b = np.flatnonzero(hit), j[hit]
            ratio = np.maximum(unit_brightness[a], unit_brightness[b]) / np.minimum(unit_brightness[a],
                                                                                    unit_brightness[b])
            similar = ratio < cfg.brightness_ratio
            rows.append(a[similar])
            cols.append(b[similar])
    r, c = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(len(r)), (r, c)), shape=(nu, nu))
    _, component = connected_components(graph, directed=False)
    comp_of_point = component[unit_of]
    # a mark needs min_voxels distinct voxels
    comp_cells = np.unique(np.stack([comp_of_point, cell_key], axis=1), axis=0)[:, 0]
    sizes = np.bincount(comp_cells, minlength=component.max() + 1)

    # Marks, numbered by position (x, then y) so the numbering does not depend on the views.
    kept = [k for k in np.flatnonzero(sizes >= cfg.min_voxels)]
    groups = {k: np.flatnonzero(comp_of_point == k) for k in kept}
    centres = {k: (points[i].min(axis=0) + points[i].max(axis=0)) / 2 for k, i in groups.items()}
    order = sorted(kept, key=lambda k: (round(float(centres[k][0]), 2), round(float(centres[k][1]), 2),
                                        float(centres[k][2])))
    marks = []
    point_mark = np.zeros(len(points), dtype=np.int32)
    for number, k in enumerate(order, start=1):
        i = groups[k]
        marks.append(lift_mark(number, points[i], rgb[i], cfg))
        point_mark[i] = number
    labels = {}
    for vi, v in enumerate(views):
        img = np.zeros(v.depth.shape, dtype=np.int32)
        mine = owner[:, 0] == vi
        img.reshape(-1)[owner[mine, 1]] = point_mark[mine]
        labels[v.name] = img
    centre = (np.asarray(WORKSPACE.lower) + np.asarray(WORKSPACE.upper)) / 2
    table_height = float(-(plane[3] + plane[0] * centre[0] + plane[1] * centre[1]) / plane[2])
    return Segmentation(tuple(marks), labels, plane, table_height)


def lift_mark(number: int, pts: np.ndarray, rgb: np.ndarray, cfg: SomConfig = SomConfig()) -> Mark:
    """Mark `number` of a segment's points (N, 3) base frame, m, and their colours (N, 3) 0..1."""
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    top = pts[:, 2] >= hi[2] - 0.006
    # The brighter half of the top band: the lit top face, not the shaded sides that reach
    # into the band (a cup's rim between its leaning walls reads 5% darker on average).
    lit = rgb[top][rgb[top].sum(axis=1) >= np.median(rgb[top].sum(axis=1))]
    albedo = np.clip(lit.mean(axis=0) / cfg.illumination, 0.0, 1.0)
    xy = pts[:, :2] - pts[:, :2].mean(axis=0)
    if len(xy) >= 3:
        w, vecs = np.linalg.eigh(np.cov(xy.T))
        major = vecs[:, int(np.argmax(w))]
    else:
        major = np.array([1.0, 0.0])
    major = major if major[0] >= 0 else -major  # a fixed sign: the axis is a line, not a direction
    along = xy @ major
    across = xy @ np.array([-major[1], major[0]])
    length = float(np.percentile(along, 98) - np.percentile(along, 2))
    width = float(np.percentile(across, 98) - np.percentile(across, 2))
    return Mark(mark=number, position=(lo + hi) / 2, extent=hi - lo, rgb=albedo, color=nearest_color(albedo)[0],
                axis=np.array([major[0], major[1], 0.0]), length=length, width=width,
                points=pts.astype(np.float32), point_rgb=rgb.astype(np.float32))


_PALETTE = np.array([[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48],
                     [145, 30, 180], [70, 240, 240], [240, 50, 230], [210, 245, 60], [250, 190, 212],
                     [0, 128, 128], [220, 190, 255], [170, 110, 40], [255, 250, 200], [128, 0, 0]], dtype=np.float64)


def draw_marks(view: CameraView, labels: np.ndarray, numbers: Sequence[int] | None = None) -> np.ndarray:
    """The view's rgb (H, W, 3) uint8 with each mark outlined and numbered.

    Outlines, not tints: a tint would change the colours the selector reasons about.
    numbers: the marks to draw (all when None)."""
    out = view.rgb.copy()
    present = [int(m) for m in np.unique(labels) if m > 0 and (numbers is None or m in numbers)]
    scale = max(0.3, view.rgb.shape[0] / 640)
    for m in present:
        mask = (labels == m).astype(np.uint8)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(out, contours, -1, tuple(int(c) for c in _PALETTE[m % len(_PALETTE)]), 1)
        ys, xs = np.nonzero(mask)
        if len(xs) < 4:
            continue
        x, y = int(np.median(xs)), int(np.median(ys))
        text = str(m)
        (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
        cv2.rectangle(out, (x - tw // 2 - 1, y - th // 2 - 2), (x + tw // 2 + 1, y + th // 2 + 1), (0, 0, 0), -1)
        cv2.putText(out, text, (x - tw // 2, y + th // 2), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1,
                    cv2.LINE_AA)
    return out


def mosaic(images: Sequence[np.ndarray], columns: int = 2) -> np.ndarray:
    """Images of one size (H, W, 3) tiled row by row; empty tiles are black."""
    h, w = images[0].shape[:2]
    rows = -(-len(images) // columns)
    out = np.zeros((rows * h, columns * w, 3), dtype=np.uint8)
    for i, im in enumerate(images):
        r, c = divmod(i, columns)
        out[r * h:(r + 1) * h, c * w:(c + 1) * w] = im
    return out
