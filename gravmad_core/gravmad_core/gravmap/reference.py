"""Algorithm 1 (GravMap generation), literally, at full resolution: the reference.

Every step of the paper's pseudocode on S_m^3 arrays, in its order. Slow (~0.1-0.3 s a
map): it defines what the fast generator (generator.py) must reproduce, and draws the
slices of `gravmad viz gravmap`.

Choices the pseudocode leaves open, shared with the fast path: the grid and rounding
(config.py, as VoxPoser), offsets U{-3..3} on the integer lattice, downsampling by keeping
every beta_d-th voxel, FPS over the kept voxels' positions from index 0 (sampling.py),
Gaussian smoothing with scipy.ndimage's defaults (truncate 4 sigma, 'reflect' borders),
and the distance map D computed in closed form (it is the distance to one voxel).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy import ndimage

from ..geometry.workspace import WORKSPACE, WorkspaceBounds
from .config import GravMapConfig, check_subgoal, finish_columns, scene_voxels, target_voxel, voxel_to_world
from .sampling import coarse_voxels, farthest_point_order, order_length, select


def reference_maps(occupied: np.ndarray, target: np.ndarray, g_open: float, initial_open: float,
                   cfg: GravMapConfig) -> tuple[np.ndarray, np.ndarray]:
    """The full-resolution cost and gripper maps (S_m, S_m, S_m) float64 of Algorithm 1.

    occupied: (M, 3) int voxel indices of the scene; target: (3,) the (offset) voxel (i', j', k').
    """
    S = cfg.map_size
    m_g = np.full((S, S, S), float(initial_open))
    m_a = np.zeros((S, S, S))
    u, v, w = np.ogrid[:S, :S, :S]
    i, j, k = (int(c) for c in target)
    D = np.sqrt(((u - i) ** 2 + (v - j) ** 2 + (w - k) ** 2).astype(np.float64))
    m_a[tuple(np.asarray(occupied).T)] = 1.0
    m_a[D < cfg.clear_radius] = 0.0
    m_a = ndimage.gaussian_filter(m_a, cfg.sigma)
    m_c = D / D.max()
    m_c = cfg.cost_weight * m_c + m_a
    m_c = (m_c - m_c.min()) / (m_c.max() - m_c.min())
    m_g[D <= cfg.radius] = g_open
    return m_c, m_g


def reference_gravmap(points: np.ndarray, position: np.ndarray, g_open: float, initial_open: float,
                      cfg: GravMapConfig = GravMapConfig(), bounds: WorkspaceBounds = WORKSPACE,
                      rng: np.random.Generator | None = None,
                      fps_backend: Literal["numpy", "torch"] = "numpy") -> np.ndarray:
    """(N_p, 5) float32 GravMap (x, y, z in the base frame, metres; cost; gripper).

    points: (N, 3) scene point cloud in the base frame (NaN rows allowed, dropped);
    position: g_pos (3,) metres; g_open / initial_open: openness in [0, 1] (1 open);
    rng: offsets the target (training); None = inference.
    """
    position = check_subgoal(position, g_open, initial_open, bounds)
    occupied = scene_voxels(points, bounds, cfg)
    target = target_voxel(position, bounds, cfg, rng)
    m_c, m_g = reference_maps(occupied, target, g_open, initial_open, cfg)
    step = cfg.downsample
    c_small, g_small = m_c[::step, ::step, ::step].ravel(), m_g[::step, ::step, ::step].ravel()
    order = farthest_point_order(coarse_voxels(cfg), order_length(cfg), backend=fps_backend)
    grid, region = select(cfg, target, order)
    voxels = np.concatenate([region, coarse_voxels(cfg)[grid]])
    cost = np.concatenate([m_c[tuple(region.T)], c_small[grid]])
    gripper = np.concatenate([m_g[tuple(region.T)], g_small[grid]])
    return finish_columns(voxel_to_world(voxels, bounds, cfg), cost, gripper, cfg)
