"""A GravMap over its scene: 3D scatters of the cost and gripper maps on the front-camera
point cloud, the literal and the default sampling side by side, and slices of the
full-resolution maps through the sub-goal."""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np

from ..data.dataset import (
    FRAME, GRAVMAP, INSTRUCTION, SUBGOAL_INITIAL, SUBGOAL_OPEN, SUBGOAL_POSITION, TASK, DatasetConfig,
    KeyposeDataset,
)
from ..gravmap import GravMapGenerator, reference_maps
from ..gravmap.config import target_voxel, voxel_to_world
from .figures import empty_figure, save_png


def plot_gravmap(episode: str | os.PathLike, out: str | os.PathLike, keyframe: int = 0,
                 config: DatasetConfig = DatasetConfig()) -> None:
    """Write the GravMap PNG of the sample at `keyframe` (0 = the first observation) of an episode file."""
    ds = KeyposeDataset([episode], config, train=False)
    if not 0 <= keyframe < len(ds):
        raise ValueError(f"keyframe {keyframe} out of range 0..{len(ds) - 1} for {episode}")
    sample = ds[keyframe]
    task = sample[TASK]
    bounds = config.bounds_for(task)
    scene = ds.scene(keyframe)
    g_pos, g_open, g_init = sample[SUBGOAL_POSITION], float(sample[SUBGOAL_OPEN][0]), float(sample[SUBGOAL_INITIAL][0])
    literal_cfg = replace(config.gravmap, sampling="literal")
    literal = GravMapGenerator(literal_cfg, bounds).generate(scene, g_pos, g_open, g_init)
    maps = {"default (sub-goal region kept)": sample[GRAVMAP], "literal Algorithm 1": literal}

    S = config.gravmap.map_size
    occupied = np.stack(np.unravel_index(scene.occupied, (S, S, S)), axis=1)
    target = target_voxel(g_pos, bounds, config.gravmap, None)
    cost, gripper = reference_maps(occupied, target, g_open, g_init, config.gravmap)
    # The scene as the map sees it: the occupied voxels' centres.
    scene_all = voxel_to_world(occupied, bounds, config.gravmap)
    scene_xyz = scene_all[:: max(1, len(scene_all) // 6000)]

    fig = empty_figure(figsize=(14, 13))
    zoom = 0.1  # m: half the side of the close-ups
    scene_near = scene_all[np.all(np.abs(scene_all - g_pos) < zoom, axis=1)]
    panels = [  # (maps key, column, close-up)
        ("default (sub-goal region kept)", 3, False), ("default (sub-goal region kept)", 4, False),
        ("literal Algorithm 1", 3, False),
        ("default (sub-goal region kept)", 3, True), ("default (sub-goal region kept)", 4, True),
        ("literal Algorithm 1", 4, True),
    ]
    for n, (name, col, close) in enumerate(panels):
        gm = maps[name]
        if close:
            gm = gm[np.all(np.abs(gm[:, :3] - g_pos) < zoom, axis=1)]
        ax = fig.add_subplot(3, 3, n + 1, projection="3d")
        ax.scatter(*(scene_near if close else scene_xyz).T, s=2 if close else 0.5, c="dimgray", alpha=0.35)
        low = -1 if col == 4 and config.gravmap.maps == "no_cost" else 0  # that ablation encodes closed as -1
        sc = ax.scatter(*gm[:, :3].T, c=gm[:, col], s=12 if close else 3,
                        cmap="coolwarm" if col == 3 else "viridis", vmin=low, vmax=1)
        ax.scatter(*g_pos, marker="x", s=60, c="black")
        if close:
            ax.set_xlim(g_pos[0] - zoom, g_pos[0] + zoom)
            ax.set_ylim(g_pos[1] - zoom, g_pos[1] + zoom)
            ax.set_zlim(g_pos[2] - zoom, g_pos[2] + zoom)
        what = "cost" if col == 3 else "gripper"
        detail = f", within {zoom * 100:.0f} cm ({len(gm)} points)" if close else ""
        ax.set_title(f"{name}: {what}{detail}", fontsize=8)
        for axis_label, setter in zip(("x (m)", "y (m)", "z (m)"), (ax.set_xlabel, ax.set_ylabel, ax.set_zlabel)):
            setter(axis_label, fontsize=7)
        ax.tick_params(labelsize=6)
        fig.colorbar(sc, ax=ax, shrink=0.6, pad=0.1)

    lo, hi = np.asarray(bounds.lower), np.asarray(bounds.upper)
    i, j, k = target
    tx, ty, tz = voxel_to_world(target, bounds, config.gravmap)
    span = int(round(zoom / ((hi[0] - lo[0]) / (S - 1))))  # voxels
    ci = np.arange(max(0, i - span), min(S, i + span + 1))
    cj = np.arange(max(0, j - span), min(S, j + span + 1))
    (x_lo, x_hi), (y_lo, y_hi) = voxel_to_world(np.array([[ci[0], cj[0], 0], [ci[-1], cj[-1], 0]]), bounds,
                                                config.gravmap)[:, :2].T
    xy, xz = (lo[0], hi[0], lo[1], hi[1]), (lo[0], hi[0], lo[2], hi[2])
    slices = [  # (title, image, extent, axis labels, colour map, sub-goal mark)
        ("cost, z slice through the sub-goal", cost[:, :, k].T, xy, ("x (m)", "y (m)"), "coolwarm", (tx, ty)),
        ("cost, y slice through the sub-goal", cost[:, j, :].T, xz, ("x (m)", "z (m)"), "coolwarm", (tx, tz)),
        (f"gripper, z slice, within {zoom * 100:.0f} cm", gripper[ci][:, cj, k].T, (x_lo, x_hi, y_lo, y_hi),
         ("x (m)", "y (m)"), "viridis", (tx, ty)),
    ]
    for n, (title, image, extent, labels, cmap, mark) in enumerate(slices):
        ax = fig.add_subplot(3, 3, 7 + n)
        im = ax.imshow(image, origin="lower", extent=extent, cmap=cmap, vmin=0, vmax=1)
        ax.plot(*mark, marker="x", color="black", markersize=8)
        ax.set_title(f"full-resolution {title}", fontsize=8)
        ax.set_xlabel(labels[0], fontsize=7)
        ax.set_ylabel(labels[1], fontsize=7)
        ax.tick_params(labelsize=6)
        fig.colorbar(im, ax=ax, shrink=0.8)
    where = ", ".join(f"{v:.3f}" for v in g_pos)
    fig.suptitle(
        f"GravMap (Algorithm 1, maps '{config.gravmap.maps}') of {task}, \"{sample[INSTRUCTION]}\"; grey: the scene "
        f"(occupied voxels of the front-camera point cloud)\nobservation frame {sample[FRAME]}; sub-goal (x) "
        f"g_pos = ({where}) m, g_open = {g_open:g}, initial openness = {g_init:g}; {len(sample[GRAVMAP])} points "
        "per map; no offsets (inference mode)", fontsize=9)
    save_png(fig, out)
