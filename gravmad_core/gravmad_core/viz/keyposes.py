"""The keypose timeline of one demo: gripper, touch and joint speed over time, keyposes and
sub-goal keyposes marked (the paper's sub-goal stage figure, for our recordings)."""

from __future__ import annotations

import os

import numpy as np

from ..data.episodes import EpisodeReader
from ..keyposes import SubgoalParams, segment_episode
from ..keyposes.discovery import STOPPING_DELTA
from .figures import new_figure, save_png


def plot_keypose_timeline(episode: str | os.PathLike, out: str | os.PathLike,
                          params: SubgoalParams = SubgoalParams()) -> None:
    """Write the timeline PNG of an episode file."""
    with EpisodeReader(episode) as r:
        meta = r.meta
        low = {k: r.low_dim(k) for k in ("time", "gripper_open", "finger_positions", "joint_velocities")}
        try:
            force = r.low_dim("touch_force")  # (T, 2) N
        except KeyError:
            force = None
    seg = segment_episode(low["gripper_open"], low["joint_velocities"], force, meta["kind"], params)
    t = low["time"]
    fig, axes = new_figure(3, 1, figsize=(9, 6.2), sharex=True)
    grip, touch, speed = axes

    grip.step(t, low["gripper_open"], where="post", color="tab:blue", label="commanded open (1) / closed (0)")
    grip.plot(t, low["finger_positions"].sum(axis=1) / 0.08, color="tab:cyan", linestyle=":",
              label="finger opening / 8 cm")
    grip.set_ylabel("gripper")
    grip.set_ylim(-0.1, 1.15)

    for f, style in ((0, "-"), (1, "--")):
        touch.plot(t, force[:, f], color="tab:orange", linestyle=style, linewidth=1, label=f"finger {f + 1} force (N)")
    touch.set_ylabel("touch force (N)")
    signal = touch.twinx()
    signal.plot(t, seg.touch.max(axis=1), color="tab:red", linewidth=1.2,
                label=f"touch signal: force/{params.touch_full_scale:g} N, {params.touch_window}-frame mean")
    signal.set_ylabel("touch signal")
    signal.set_ylim(bottom=0)

    speed.plot(t, np.abs(low["joint_velocities"]).max(axis=1), color="tab:green", label="max |joint velocity|")
    speed.axhline(STOPPING_DELTA, color="tab:green", linestyle=":", linewidth=1, label="stopping delta")
    speed.set_ylabel("rad/s")
    speed.set_xlabel("time (s)")

    for ax in axes:
        for k in seg.keyposes:
            ax.axvline(t[k], color="gray", linestyle="--", linewidth=0.8, alpha=0.7)
        for k in seg.subgoals:
            ax.axvline(t[k], color="crimson", linewidth=2.0, alpha=0.45)
    for n, k in enumerate(seg.keyposes, 1):
        grip.annotate(f"K{n}" + ("*" if k in seg.subgoals else ""), (t[k], 1.08), ha="center", fontsize=8,
                      color="crimson" if k in seg.subgoals else "dimgray")
    grip.plot([], [], color="gray", linestyle="--", label="keypose")
    grip.plot([], [], color="crimson", linewidth=2, alpha=0.45, label="sub-goal keypose (*)")
    grip.legend(loc="center left", fontsize=7, framealpha=0.8)
    lines = touch.get_legend_handles_labels()
    extra = signal.get_legend_handles_labels()
    touch.legend(lines[0] + extra[0], lines[1] + extra[1], loc="upper left", fontsize=7, framealpha=0.8)
    speed.legend(loc="upper right", fontsize=7, framealpha=0.8)
    n = len(seg.subgoals)
    fig.suptitle(f"{meta['task']} (variation {meta['variation']}, seed {meta['seed']}, {meta['kind']}): "
                 f"{len(seg.keyposes)} keyposes, {n} sub-goal{'s' if n != 1 else ''}\n\"{meta['instruction']}\"",
                 fontsize=9)
    save_png(fig, out)
