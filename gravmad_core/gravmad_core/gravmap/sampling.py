"""Which voxels a GravMap keeps: farthest point sampling of the downsampled grid, and the
sub-goal region.

FPS runs on integer voxel coordinates with exact integer distances, so ties (a regular grid
is full of them) break the same way in every backend: the lowest index wins. It starts at
index 0 (the grid corner at the workspace's lower bounds), as pytorch3d's
`sample_farthest_points` does without a random start, so the literal algorithm's points are
the same for every map: the generator computes them once.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Literal

import numpy as np
import torch

from .config import GravMapConfig, ball_offsets


def farthest_point_order(points: np.ndarray, n: int, start: int = 0,
                         backend: Literal["numpy", "torch"] = "numpy") -> np.ndarray:
    """Indices (n,) int64 of `n` farthest-point-sampled rows of integer points (N, 3)."""
    if not 1 <= n <= len(points):
        raise ValueError(f"cannot sample {n} of {len(points)} points")
    if backend == "torch":
        return _fps_torch(torch.from_numpy(np.array(points, dtype=np.int64)), n, start).numpy()
    pts = np.asarray(points, dtype=np.int64)
    nearest = np.full(len(pts), np.iinfo(np.int64).max)  # squared distance to the chosen set
    order = np.empty(n, dtype=np.int64)
    current = start
    for i in range(n):
        order[i] = current
        diff = pts - pts[current]
        np.minimum(nearest, np.einsum("ij,ij->i", diff, diff), out=nearest)
        current = int(np.argmax(nearest))  # first maximum on ties
    return order


def _fps_torch(pts: torch.Tensor, n: int, start: int) -> torch.Tensor:
    nearest = torch.full((len(pts),), torch.iinfo(torch.int64).max, dtype=torch.int64)
    order = torch.empty(n, dtype=torch.int64)
    current = start
    for i in range(n):
        order[i] = current
        diff = pts - pts[current]
        torch.minimum(nearest, (diff * diff).sum(dim=1), out=nearest)
        current = int(torch.argmax(nearest))  # first maximum on ties (documented)
    return order


def coarse_voxels(cfg: GravMapConfig) -> np.ndarray:
    """(S_c^3, 3) int64 full-resolution indices of the downsampled grid's voxels, C order (read-only)."""
    return _coarse_voxels(cfg.map_size, cfg.downsample)


@lru_cache(maxsize=8)
def _coarse_voxels(map_size: int, downsample: int) -> np.ndarray:
    axis = np.arange(0, map_size, downsample)
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    grid.flags.writeable = False
    return grid


def order_length(cfg: GravMapConfig) -> int:
    """How much of the grid's FPS order the samplers may need: N_p, plus (for 'subgoal') the
    grid voxels that can fall inside one gripper region and are skipped."""
    extra = (int(2 * cfg.radius // cfg.downsample) + 1) ** 3 if cfg.sampling == "subgoal" else 0
    return min(cfg.num_points + extra, cfg.coarse_size ** 3)


@lru_cache(maxsize=8)
def _cached_order(map_size: int, downsample: int, length: int) -> np.ndarray:
    order = farthest_point_order(_coarse_voxels(map_size, downsample), length)
    order.flags.writeable = False
    return order


def grid_fps_order(cfg: GravMapConfig) -> np.ndarray:
    """The downsampled grid's FPS order (order_length(cfg),), computed once per grid."""
    return _cached_order(cfg.map_size, cfg.downsample, order_length(cfg))


def select(cfg: GravMapConfig, target: np.ndarray, order: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The voxels a GravMap keeps, given the grid's FPS order.

    Returns (grid, region): grid (n_g,) int64 indices into coarse_voxels(cfg); region (n_r, 3)
    int64 full-resolution voxels, n_g + n_r = N_p. 'literal': the first N_p FPS points, no
    region. 'subgoal': region = every voxel within beta_r of the target (clipped to the grid),
    grid = the first FPS points outside the region.
    """
    if cfg.sampling == "literal":
        return order[: cfg.num_points], np.empty((0, 3), dtype=np.int64)
    region = target + ball_offsets(cfg.radius)
    region = region[np.all((region >= 0) & (region < cfg.map_size), axis=1)]
    grid = coarse_voxels(cfg)[order]
    d = np.sqrt(((grid - target) ** 2).sum(axis=1))
    outside = order[d > cfg.radius]
    return outside[: cfg.num_points - len(region)], region
