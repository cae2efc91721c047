"""slide_block_to_color_target: push a block onto the square of the named colour."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as p

from .assets import rgba
from .base import ObjectInfo, Task, TaskKind, Waypoint, top_down

TARGET_COLORS = ("green", "blue", "rose", "yellow")  # RLBench's green, blue, pink, yellow
BLOCK_HALF = 0.025
TARGET_HALF = 0.05  # m: half the side of a target square
TARGET_DISTANCE = 0.15  # m from the block's start to each target
FINGER_HALF_THICKNESS = 0.012  # m: closed fingers' extent along the push direction


class SlideBlockToColorTarget(Task):
    name = "slide_block_to_color_target"
    kind = TaskKind.TOUCH
    variation_count = len(TARGET_COLORS)

    def build(self) -> None:
        self.start = np.array([self.rng.uniform(0.42, 0.52), self.rng.uniform(-0.08, 0.08)])
        directions = np.array([[1, 0], [-1, 0], [0, 1], [0, -1]], dtype=float)
        self.rng.shuffle(directions)
        self.targets = {c: self.start + TARGET_DISTANCE * d for c, d in zip(TARGET_COLORS, directions)}
        for color, xy in self.targets.items():
            self.world.add_box(f"target_{color}", (TARGET_HALF, TARGET_HALF, 0.0005), (*xy, 0.0005),
                               rgba(color), mass=0.0, collide=False)
        self.world.add_box("block", (BLOCK_HALF,) * 3, (*self.start, BLOCK_HALF), (0.9, 0.9, 0.9, 1.0),
                           mass=0.1, friction=0.5)

    @property
    def color(self) -> str:
        return TARGET_COLORS[self.variation]

    def block_xy(self) -> np.ndarray:
        return np.array(p.getBasePositionAndOrientation(self.world.body("block"), physicsClientId=self.world.client)[0][:2])

    def instructions(self) -> list[str]:
        c = self.color
        return [
            f"slide the block to {c} target",
            f"slide the block onto the {c} square",
            f"push the block until it is sitting on top of the {c} target",
            f"slide the block towards the {c} plane",
            f"cover the {c} target with the block by pushing the block in its direction",
        ]

    def success(self) -> bool:
        return bool(np.all(np.abs(self.block_xy() - self.targets[self.color]) < TARGET_HALF))

    def expert(self) -> Iterator[Waypoint]:
        block, target = self.block_xy(), self.targets[self.color]
        u = (target - block) / np.linalg.norm(target - block)
        # Fingers side by side across the push direction for a broad contact.
        orientation = top_down(float(np.arctan2(u[1], u[0])) + np.pi / 2)
        behind = block - u * (BLOCK_HALF + FINGER_HALF_THICKNESS + 0.03)
        end = target - u * (BLOCK_HALF + FINGER_HALF_THICKNESS)
        z = BLOCK_HALF
        yield Waypoint((*behind, z + 0.08), orientation, "close")
        yield Waypoint((*behind, z), orientation, "close", "linear")
        yield Waypoint((*end, z), orientation, "close", "linear", ("block",))
        yield Waypoint((*end, z + 0.08), orientation, "close", "linear", ("block",))

    def objects(self) -> list[ObjectInfo]:
        targets = [
            ObjectInfo(f"target_{c}", (float(xy[0]), float(xy[1]), 0.0005), (2 * TARGET_HALF, 2 * TARGET_HALF, 0.001),
                       color=c, rgba=rgba(c), attributes={"kind": "target"})
            for c, xy in self.targets.items()
        ]
        return [self.object_info("block", kind="block")] + targets
