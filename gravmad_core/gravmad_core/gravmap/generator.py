"""The fast GravMap generator used for training and inference.

It computes Algorithm 1's values only where the GravMap keeps points, instead of on the
S_m^3 grid: the same points and gripper values as the literal reference (reference.py), and
costs within 1e-3 of it (tests/gravmap; benchmarks/gravmap_speed.py measures the maximum).

How. Gaussian smoothing is linear and separable: smoothing along one axis is a matrix K
(S_m x S_m, built by scipy.ndimage.gaussian_filter1d from the identity, so borders and
truncation are scipy's). The avoidance map at the kept voxels is therefore
    m_a = (K_r x K_r x K_r) . (occupancy - occupancy within the clearing radius),
with K_r the rows of K at the downsampled indices. The first term depends only on the scene:
`prepare` computes it once per observation (SceneField). The second term touches only the
occupied voxels within 0.15 S_m of the target, a small dense block: `generate` computes it
per map. Values off the downsampled grid (the sub-goal region; the target and the grid's
corners) interpolate m_a trilinearly (sigma = 10 voxels is 2.5 grid steps). The final
normalisation takes its minimum and maximum over the grid, the region, the target and the
corners instead of all S_m^3 voxels: the cost grows with the distance to the target and m_a
is smooth, so the extremes lie there or next to them.

Why the default sampling is not the literal one. On a 1 m workspace the literal map keeps
1024 FPS points of the 25^3 downsampled grid, ~10 voxels apart: only ~10% of maps have any
point inside the 3-voxel gripper region, and the lowest-cost kept point lies ~5 cm from the
sub-goal. The 'subgoal' sampling keeps the whole gripper region at full resolution (123
voxels: the exact minimum and the target openness) plus the grid's FPS points outside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse

from ..geometry.workspace import WORKSPACE, WorkspaceBounds
from .config import (
    GravMapConfig, GravMapError, ball_offsets, check_subgoal, finish_columns, scene_voxels, target_voxel,
    voxel_to_world,
)
from .sampling import coarse_voxels, grid_fps_order, select


_BLAS_SINGLE_THREAD_MNK = 65536 * 4  # OpenBLAS runs a GEMM on the calling thread up to this m*n*k


def _matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b in row blocks that OpenBLAS runs on the calling thread. These products are too
    small to gain from threads, and on a busy machine waiting for BLAS threads made them
    10-50x slower (measured: 9.7 ms -> 0.19 ms for (2500, 100) @ (100, 25) on 2 shared cores)."""
    rows = max(1, _BLAS_SINGLE_THREAD_MNK // (b.shape[0] * b.shape[1]))
    if len(a) <= rows:
        return a @ b
    out = np.empty((len(a), b.shape[1]), dtype=np.result_type(a, b))
    for i in range(0, len(a), rows):
        np.matmul(a[i:i + rows], b, out=out[i:i + rows])
    return out


@dataclass(frozen=True)
class SceneField:
    """What a GravMap needs from one observation, prepared once (GravMapGenerator.prepare).

    occupied: (M,) int32 flat indices (i * S_m^2 + j * S_m + k) of the occupied voxels, sorted;
    smoothed: (S_c, S_c, S_c) float32, the Gaussian-smoothed occupancy at the downsampled voxels.
    """

    occupied: np.ndarray
    smoothed: np.ndarray


class GravMapGenerator:
    """GravMaps for one configuration and workspace: `prepare` a scene, then `generate` maps."""

    def __init__(self, cfg: GravMapConfig = GravMapConfig(), bounds: WorkspaceBounds = WORKSPACE) -> None:
        self.cfg, self.bounds = cfg, bounds
        S = cfg.map_size
        # kernel[:, q]: the 1-D smoothed impulse at q, exactly what gaussian_filter applies per
        # axis (the same on every axis: S_m voxels and sigma in voxels). Kept transposed at the
        # downsampled rows, (S_m, S_c): row slices stay contiguous, and numpy's matmul takes a
        # slow loop on strided operands.
        kernel = ndimage.gaussian_filter1d(np.eye(S), cfg.sigma, axis=0)
        self._kernel = np.ascontiguousarray(kernel[:: cfg.downsample].T, dtype=np.float32)
        self._grid = coarse_voxels(cfg)  # (S_c^3, 3)
        self._axis = np.arange(0, S, cfg.downsample)  # (S_c,) the kept indices per axis
        self._order = grid_fps_order(cfg)
        self._clear = ball_offsets(cfg.clear_radius, strict=True)  # cleared offsets, D < 0.15 S_m
        self._reach = int(np.abs(self._clear).max(initial=0))
        # The largest integer d^2 with sqrt(d^2) < clear radius: the same voxels, in integers.
        self._clear_d2 = int((self._clear ** 2).sum(axis=1).max(initial=-1))
        corners = np.array(np.meshgrid(*[[0, S - 1]] * 3, indexing="ij")).reshape(3, -1).T
        self._corners = corners  # (8, 3)

    # -- per observation ----------------------------------------------------------------
    def prepare(self, points: np.ndarray) -> SceneField:
        """The scene field of a point cloud (N, 3) in the base frame (NaN rows are dropped,
        points outside the workspace cropped; none left is an error)."""
        S = self.cfg.map_size
        voxels = scene_voxels(points, self.bounds, self.cfg)
        flat = np.ravel_multi_index(tuple(voxels.T), (S, S, S)).astype(np.int32)  # sorted already
        # The z contraction as a sparse product (one row per occupied (x, y) column): the
        # occupancy is mostly empty, and dense it would be the largest product here.
        columns = sparse.csr_matrix((np.ones(len(voxels), dtype=np.float32), (flat // S, voxels[:, 2])),
                                    shape=(S * S, S))
        return SceneField(flat, self._contract_xy(np.asarray(columns @ self._kernel).reshape(S, S, -1), (0, 0)))

    def _smooth(self, block: np.ndarray, origin: tuple[int, int, int]) -> np.ndarray:
        """(K_r x K_r x K_r) . block for a dense block (nx, ny, nz) at voxel `origin`:
        (S_c, S_c, S_c) float32, three matrix products."""
        (ox, oy, oz), (nx, ny, nz) = origin, block.shape
        rz = self._kernel[oz:oz + nz]
        return self._contract_xy(_matmul(block.reshape(nx * ny, nz), rz).reshape(nx, ny, -1), (ox, oy))

    def _contract_xy(self, t: np.ndarray, origin: tuple[int, int]) -> np.ndarray:
        """Finish the smoothing of (nx, ny, S_c), already contracted along z, at (x, y) origin."""
        (ox, oy), (nx, ny, c) = origin, t.shape
        ry, rx = self._kernel[oy:oy + ny], self._kernel[ox:ox + nx]
        t = _matmul(t.transpose(0, 2, 1).reshape(nx * c, ny), ry)  # (nx*c, c): y contracted
        t = _matmul(np.ascontiguousarray(t.reshape(nx, c * c).T), rx)  # (c*c, c): x contracted
        return np.ascontiguousarray(t.reshape(c, c, c).transpose(2, 1, 0))

    # -- per map --------------------------------------------------------------------------
    def generate(self, scene: SceneField, position: np.ndarray, g_open: float, initial_open: float,
                 rng: np.random.Generator | None = None) -> np.ndarray:
        """(N_p, 5) float32 GravMap (x, y, z in the base frame, metres; cost; gripper).

        position: g_pos (3,) metres, inside the workspace; g_open / initial_open: openness in
        [0, 1] (1 open); rng: offsets the target by U{-beta_o..beta_o} voxels (training only).
        """
        cfg = self.cfg
        position = check_subgoal(position, g_open, initial_open, self.bounds)
        if scene.smoothed.shape != (self._kernel.shape[1],) * 3:
            raise GravMapError("the scene field was prepared for another grid")
        target = target_voxel(position, self.bounds, cfg, rng)
        avoid = scene.smoothed - self._cleared_part(scene, target)  # (S_c,)*3 m_a at the grid

        # D at the grid, separably: (S_c,) squared distances per axis, summed by broadcasting.
        dx, dy, dz = ((self._axis - t) ** 2 for t in target)
        grid_dist = np.sqrt(dx[:, None, None] + dy[None, :, None] + dz[None, None, :]).ravel()
        d_max = float(np.linalg.norm(np.maximum(target, cfg.map_size - 1 - target)))
        grid_cost = cfg.cost_weight * grid_dist / d_max + avoid.ravel()
        grid_idx, region = select(cfg, target, self._order)
        # Off-grid values: the region, the target (the minimum) and the corners (the maximum).
        extra = np.concatenate([region, target[None], self._corners])
        extra_cost = (cfg.cost_weight * np.sqrt(((extra - target) ** 2).sum(axis=1)) / d_max
                      + ndimage.map_coordinates(avoid, (extra / cfg.downsample).T, order=1, mode="nearest"))
        lo = min(grid_cost.min(), extra_cost.min())
        hi = max(grid_cost.max(), extra_cost.max())

        voxels = np.concatenate([region, self._grid[grid_idx]])
        cost = (np.concatenate([extra_cost[: len(region)], grid_cost[grid_idx]]) - lo) / (hi - lo)
        near = np.concatenate([np.ones(len(region), dtype=bool), grid_dist[grid_idx] <= cfg.radius])
        gripper = np.where(near, float(g_open), float(initial_open))
        return finish_columns(voxel_to_world(voxels, self.bounds, cfg), cost, gripper, cfg)

    def _cleared_part(self, scene: SceneField, target: np.ndarray) -> np.ndarray:
        """The smoothed occupancy of the occupied voxels that the clearing removes."""
        S, r = self.cfg.map_size, self._reach
        lo = np.maximum(target - r, 0)
        hi = np.minimum(target + r, S - 1)
        flat = scene.occupied
        window = flat[np.searchsorted(flat, lo[0] * S * S):np.searchsorted(flat, (hi[0] + 1) * S * S)]
        x, y, z = window // (S * S), window // S % S, window % S
        d2 = (x - target[0]) ** 2 + (y - target[1]) ** 2 + (z - target[2]) ** 2
        keep = d2 <= self._clear_d2
        block = np.zeros(tuple(hi - lo + 1), dtype=np.float32)
        block[x[keep] - lo[0], y[keep] - lo[1], z[keep] - lo[2]] = 1.0
        return self._smooth(block, tuple(lo))
