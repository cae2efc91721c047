"""GravMap parameters, the voxel grid over the workspace, and input checks.

Shared by the literal reference (reference.py) and the fast generator (generator.py), so
that both voxelize, offset and validate in exactly one way.

The grid follows VoxPoser, which GravMAD adapts: S_m voxels per axis spanning the
workspace bounds inclusive, voxel index = round((p - lower) / (upper - lower) * (S_m - 1)),
so a 1 m workspace at S_m = 100 has voxels 1/99 m apart and voxel 0 / S_m - 1 sit on the
bounds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..geometry.workspace import WorkspaceBounds

MAPS = ("full", "no_cost", "no_gripper")  # the paper's GravMap and its two ablations
SAMPLINGS = ("subgoal", "literal")
COLUMNS = ("x", "y", "z", "cost", "gripper")  # the GravMap's (N_p, 5) columns


class GravMapError(ValueError):
    """Input that would give a wrong GravMap: a sub-goal outside the workspace, NaN, no scene."""


@dataclass(frozen=True)
class GravMapConfig:
    """Algorithm 1's parameters (the paper's values by default) and the variant.

    maps: 'full'; 'no_cost' (the "w/o cost map" ablation: cost column 0, gripper closed
      encoded as -1 as the paper's appendix does, i.e. gripper column 2 * openness - 1);
      'no_gripper' (the "w/o gripper map" ablation: gripper column 0).
    sampling: 'literal' = Algorithm 1 as written: FPS of N_p points over the downsampled
      grid (which misses the sub-goal region: see generator.py); 'subgoal' (default) =
      every full-resolution voxel within `radius` of the target (the gripper region) plus
      the first of the grid's FPS points outside it, N_p points in all.
    """

    map_size: int = 100  # S_m voxels per axis
    offset_range: int = 3  # beta_o voxels: training offsets U{-3..3} per axis
    radius: float = 3.0  # beta_r voxels: the gripper region
    downsample: int = 4  # beta_d: keep every 4th voxel per axis
    num_points: int = 1024  # N_p
    clear_fraction: float = 0.15  # occupancy cleared within 0.15 * S_m voxels of the target
    sigma: float = 10.0  # voxels, Gaussian smoothing of the avoidance map
    cost_weight: float = 2.0  # cost map = cost_weight * distance + avoidance
    maps: Literal["full", "no_cost", "no_gripper"] = "full"
    sampling: Literal["subgoal", "literal"] = "subgoal"

    def __post_init__(self) -> None:
        if self.maps not in MAPS:
            raise ValueError(f"maps must be one of {MAPS}, got {self.maps!r}")
        if self.sampling not in SAMPLINGS:
            raise ValueError(f"sampling must be one of {SAMPLINGS}, got {self.sampling!r}")
        if self.map_size < 2 or self.downsample < 1 or self.offset_range < 0:
            raise ValueError("map_size >= 2, downsample >= 1 and offset_range >= 0 are required")
        if not (self.radius >= 0 and self.sigma > 0 and self.cost_weight > 0 and self.clear_fraction >= 0):
            raise ValueError("radius, sigma, cost_weight and clear_fraction must be positive")
        if not 1 <= self.num_points <= self.coarse_size ** 3:
            raise ValueError(f"num_points must be in 1..{self.coarse_size ** 3} (the downsampled grid)")
        if self.sampling == "subgoal" and self.num_points <= len(ball_offsets(self.radius)):
            raise ValueError(f"num_points must exceed the {len(ball_offsets(self.radius))} voxels of the gripper region")

    @property
    def coarse_size(self) -> int:
        """Voxels per axis after downsampling (25 for the paper's values)."""
        return len(range(0, self.map_size, self.downsample))

    @property
    def clear_radius(self) -> float:
        """Voxels: occupancy closer than this to the target is cleared (15 for the paper's values)."""
        return self.clear_fraction * self.map_size


def ball_offsets(radius: float, strict: bool = False) -> np.ndarray:
    """(n, 3) int64 voxel offsets at distance <= radius (< radius if strict), in lexicographic order.

    Distances are compared as sqrt(d^2) against radius, exactly as the reference compares
    its distance map, so both select the same voxels.
    """
    r = int(np.ceil(radius))
    o = np.stack(np.meshgrid(*[np.arange(-r, r + 1)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    d = np.sqrt((o * o).sum(axis=1))
    return o[d < radius] if strict else o[d <= radius]


def voxel_size(bounds: WorkspaceBounds, cfg: GravMapConfig) -> np.ndarray:
    """(3,) metres between voxel centres along x, y, z."""
    return (np.asarray(bounds.upper) - np.asarray(bounds.lower)) / (cfg.map_size - 1)


def world_to_voxel(points: np.ndarray, bounds: WorkspaceBounds, cfg: GravMapConfig) -> np.ndarray:
    """(..., 3) base-frame metres -> (..., 3) int64 voxel indices (nearest voxel, unclipped)."""
    lo = np.asarray(bounds.lower)
    return np.floor((np.asarray(points, dtype=np.float64) - lo) / voxel_size(bounds, cfg) + 0.5).astype(np.int64)


def voxel_to_world(voxels: np.ndarray, bounds: WorkspaceBounds, cfg: GravMapConfig) -> np.ndarray:
    """(..., 3) voxel indices -> (..., 3) base-frame metres of the voxel centres."""
    return np.asarray(bounds.lower) + np.asarray(voxels, dtype=np.float64) * voxel_size(bounds, cfg)


def scene_voxels(points: np.ndarray, bounds: WorkspaceBounds, cfg: GravMapConfig) -> np.ndarray:
    """The occupied voxels (M, 3) int64 of a scene point cloud (N, 3) in the base frame, in
    C order of their flat index.

    Non-finite points (pixels without depth) are dropped and so are points outside the
    bounds (cropped, not clamped onto the border as VoxPoser does, which would invent
    occupancy there). An empty result is an error: a map without a scene is not a map.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise GravMapError(f"scene points must be (N, 3), got shape {p.shape}")
    # Column by column (axis-1 reductions are slow in numpy); NaN fails every comparison.
    lo, hi = np.asarray(bounds.lower), np.asarray(bounds.upper)
    keep = np.ones(len(p), dtype=bool)
    for a in range(3):
        keep &= (p[:, a] >= lo[a]) & (p[:, a] <= hi[a])
    if not keep.any():
        raise GravMapError("the scene point cloud has no finite point inside the workspace")
    S = cfg.map_size
    v = np.minimum(world_to_voxel(p[keep], bounds, cfg), S - 1)
    occupied = np.zeros(S ** 3, dtype=bool)  # a grid of flags: faster than np.unique here
    occupied[np.ravel_multi_index(tuple(v.T), (S, S, S))] = True
    return np.stack(np.unravel_index(np.flatnonzero(occupied), (S, S, S)), axis=1)


def check_subgoal(position: np.ndarray, open_: float, initial_open: float, bounds: WorkspaceBounds) -> np.ndarray:
    """Validate a sub-goal: g_pos (3,) finite and inside the bounds, openness values in [0, 1]."""
    g = np.asarray(position, dtype=np.float64)
    if g.shape != (3,):
        raise GravMapError(f"sub-goal position must be (3,), got shape {g.shape}")
    if not np.all(np.isfinite(g)):
        raise GravMapError(f"sub-goal position {g.tolist()} is not finite")
    if not bounds.contains(g):
        raise GravMapError(f"sub-goal position {g.round(4).tolist()} is outside the workspace "
                           f"{bounds.lower}..{bounds.upper}")
    for name, value in (("g_open", open_), ("initial openness", initial_open)):
        if not (np.isfinite(value) and 0.0 <= value <= 1.0):
            raise GravMapError(f"{name} must be in [0, 1], got {value}")
    return g


def offset_target(position: np.ndarray, bounds: WorkspaceBounds, cfg: GravMapConfig,
                  rng: np.random.Generator | None) -> np.ndarray:
    """(3,) metres: the sub-goal moved by U{-beta_o..beta_o} whole voxels per axis when `rng` is
    given (training only), clamped to the bounds (an offset may not leave the grid). Its voxel
    is the map's target; the position itself keeps what voxelizing drops (the 'target' frame)."""
    p = np.asarray(position, dtype=np.float64)
    if rng is None:
        return p
    k = rng.integers(-cfg.offset_range, cfg.offset_range + 1, size=3)
    return np.clip(p + k * voxel_size(bounds, cfg), bounds.lower, bounds.upper)


def target_voxel(position: np.ndarray, bounds: WorkspaceBounds, cfg: GravMapConfig,
                 rng: np.random.Generator | None) -> np.ndarray:
    """(3,) int64 (i', j', k'): the voxel of offset_target, on the grid."""
    return np.clip(world_to_voxel(offset_target(position, bounds, cfg, rng), bounds, cfg), 0, cfg.map_size - 1)


def finish_columns(points_xyz: np.ndarray, cost: np.ndarray, gripper: np.ndarray, cfg: GravMapConfig) -> np.ndarray:
    """(N_p, 5) float32 GravMap (x, y, z, cost, gripper) with the variant's columns applied."""
    if cfg.maps == "no_cost":
        cost = np.zeros_like(cost)
        gripper = 2.0 * gripper - 1.0  # closed -> -1 (paper appendix): a zero map is unusable
    elif cfg.maps == "no_gripper":
        gripper = np.zeros_like(gripper)
    return np.column_stack([points_xyz, cost, gripper]).astype(np.float32)
