"""Pictures of the detector and the planner for the docs.

    .venv/bin/python benchmarks/foundation_pictures.py

docs/foundation_som.png: the Set-of-Mark marks fused over the four cameras (front, left
shoulder, right shoulder, wrist), one row per scene. docs/foundation_subgoals.png: each
task's planned sub-goals (som detector, offline planner) on the front camera, numbered in
order, green where the gripper is open at the sub-goal and red where it is closed.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from gravmad_core.fileio import atomic_write_bytes
from gravmad_core.foundation.detector import SomDetector
from gravmad_core.foundation.planner import OfflinePlanner
from gravmad_core.foundation.som import mosaic
from gravmad_core.foundation.viz import draw_subgoals
from sim_bridge import foundation_glue as glue
from sim_bridge.tasks import make_task

DOCS = Path(__file__).resolve().parent.parent / "docs"
SOM_SCENES = [("push_button_light", 4, 1), ("open_drawer", 0, 1), ("meat_off_grill", 0, 1),
              ("slide_block_to_color_target", 3, 1)]
SIZE = 256


def caption(image: np.ndarray, text: str, width: int = 44) -> np.ndarray:
    """The image with a black strip of two text lines on top (rgb uint8)."""
    words, lines = text.split(), [""]
    for w in words:
        if len(lines[-1]) + len(w) + 1 > width and len(lines) < 2:
            lines.append("")
        lines[-1] = (lines[-1] + " " + w).strip()
    strip = np.zeros((30, image.shape[1], 3), dtype=np.uint8)
    for i, line in enumerate(lines):
        cv2.putText(strip, line, (4, 12 + 13 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (255, 255, 255), 1, cv2.LINE_AA)
    return np.concatenate([strip, image], axis=0)


def png(path: Path, rgb: np.ndarray) -> None:
    ok, data = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok
    atomic_write_bytes(path, data.tobytes())
    print(f"wrote {path}")


def main() -> None:
    world = glue.make_world(SIZE)
    detector, planner = SomDetector(), OfflinePlanner()
    rows = []
    for name, variation, seed in SOM_SCENES:
        task = make_task(name, world, variation, seed)
        obs, _ = glue.observe(task)
        result = detector.run(task.instruction, obs)
        row = mosaic([result.images[v.name] for v in obs.views], columns=4)
        rows.append(caption(row, f"{name}: {len(result.segmentation.marks)} marks, "
                                 f"{len(result.context.objects)} selected for '{task.instruction}'", width=160))
    png(DOCS / "foundation_som.png", np.concatenate(rows, axis=0))
    tiles = []
    for name, variation in [("open_drawer", 2), ("slide_block_to_color_target", 0), ("push_buttons", 45),
                            ("meat_off_grill", 1), ("close_drawer", 0), ("open_drawer_small", 1),
                            ("push_button_light", 7), ("meat_on_grill", 0)]:
        task = make_task(name, world, variation, 2)
        obs, _ = glue.observe(task)
        plan = planner.plan(task.instruction, detector.detect(task.instruction, obs))
        front = next(v for v in obs.views if v.name == "front")
        tiles.append(caption(draw_subgoals(front, plan), task.instruction))
    png(DOCS / "foundation_subgoals.png", mosaic(tiles, columns=4))
    world.close()


if __name__ == "__main__":
    main()
