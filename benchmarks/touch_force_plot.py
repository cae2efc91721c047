"""Plot a push_buttons demo's per-finger touch force over time, with presses and keyposes.

    .venv/bin/python benchmarks/touch_force_plot.py

Writes docs/push_buttons_touch_force.png (the paper's appendix figure, in our simulator).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sim_bridge.expert import ExpertRunner  # noqa: E402
from sim_bridge.recording import record_episode  # noqa: E402
from sim_bridge.world.world import World  # noqa: E402

OUT = Path(__file__).resolve().parent.parent / "docs" / "push_buttons_touch_force.png"


def main() -> None:
    episode, why = record_episode(World(("front",), 64), ExpertRunner(), "push_buttons", 45, 0)
    if episode is None:
        raise SystemExit(why)
    t = episode.low_dim["time"]
    force = episode.low_dim["touch_force"]
    fig, ax = plt.subplots(figsize=(8, 3.2), dpi=120)
    ax.plot(t, force[:, 0], label="left finger")
    ax.plot(t, force[:, 1], label="right finger", linestyle="--")
    for k in episode.meta["keyposes"]:
        ax.axvline(t[k], color="gray", alpha=0.4, linewidth=1)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("touch force (N)")
    ax.set_title(f"push_buttons, three presses (grey lines: keyposes)\n\"{episode.meta['instruction']}\"",
                 fontsize=9)
    ax.legend(loc="upper left")
    fig.tight_layout()
    OUT.parent.mkdir(exist_ok=True)
    fig.savefig(OUT)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
