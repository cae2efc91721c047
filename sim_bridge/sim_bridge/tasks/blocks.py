"""Block tower tasks: stack_blocks (base) and condition_block (novel).

Cubes of several colours lie on the table beside a stacking zone (a marking). The expert
builds towers one block at a time: above the block, grasp, lift, above the tower, lower and
release (RLBench's five stack_blocks waypoints), and straight up again before the next block.
Towers are read from the simulator: blocks resting on the table with blocks resting squarely
on top of them.
"""

from __future__ import annotations

import abc
from collections.abc import Iterator

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from gravmad_core.geometry.workspace import TABLE_MIDDLE_XY

from .assets import (
    COLOR_NAMES, NEAR_GRASP_X, add_cube, grasped, hand_clearance, rgba, scatter, top_down_near, touched,
)
from .base import ObjectInfo, Task, TaskKind, Waypoint

BLOCK_HALF = 0.022  # m: 4.4 cm cubes
BLOCK_SIZE = 2 * BLOCK_HALF
# m: fingertips ~2.3 cm above the table. Gripped lower (5 mm above the centre), the bevel at
# the fingertips now and then locked on the block as it was let go: 3 of 180 stack_blocks
# demos (seeds 0-2) failed so, none of the same 180 gripped here.
GRASP_ABOVE_CENTER = 0.012
DROP = 0.003  # m above its resting height at which a block is let go
LIFT = 0.1  # m
ZONE_HALF = 0.05  # m: half the side of the stacking zone
ZONE_RGBA = (0.2, 0.2, 0.2, 1.0)
LEVEL_TOLERANCE = 0.008  # m: a block rests on the one below when this close to one block higher
STACK_TOLERANCE = 0.02  # m: ... and its centre this close to above the lower one's
BLOCKS = 7
# m per finger: one control period after the command to open, free fingers are ~35 mm apart
# from the middle; fingers stuck on a block stay at ~23 mm.
STUCK_FINGERS = 0.03
TWIST = 0.15  # rad the open hand turns to come free of a block it stuck on
# Times the hand closes on a released block and opens again while a finger still touches it.
REGRIPS = 2


class _BlocksTask(Task):
    """BLOCKS cubes (their colours set by the subclass) and a stacking zone, spread on the table."""

    kind = TaskKind.GRASPING
    has_zone: bool = True  # whether the stacking zone is marked on the table (it is kept clear either way)

    @abc.abstractmethod
    def block_colors(self) -> list[str]:
        """The colour of each of the BLOCKS blocks, sampled with self.rng where needed."""

    def build(self) -> None:
        self.colors = self.block_colors()
        self.zone = scatter(self.rng, 1, 0.0, x=(0.42, 0.5), y=(-0.08, 0.08))[0]
        if self.has_zone:
            self.world.add_box("stacking_zone", (ZONE_HALF, ZONE_HALF, 0.0005), (*self.zone, 0.0005), ZONE_RGBA,
                               mass=0.0, collide=False)
        # Clear of the zone by more than the open fingers' reach, so that releasing on a
        # tower never touches a neighbour.
        spots = scatter(self.rng, len(self.colors), 0.1, x=NEAR_GRASP_X, avoid=[self.zone], avoid_gap=0.14)
        self.blocks: list[int] = []
        for k, (color, xy) in enumerate(zip(self.colors, spots)):
            yaw = float(self.rng.uniform(-np.pi / 4, np.pi / 4))
            self.blocks.append(add_cube(self.world, f"block_{k}", BLOCK_HALF, (*xy, BLOCK_HALF), rgba(color), yaw))

    def block_pose(self, block: int) -> tuple[np.ndarray, float]:
        """Centre (m, base frame) and yaw (rad) of a block."""
        pos, orn = p.getBasePositionAndOrientation(block, physicsClientId=self.world.client)
        return np.asarray(pos), float(Rotation.from_quat(orn).as_euler("xyz")[2])

    def towers(self) -> list[list[int]]:
        """Every tower of two or more blocks, bottom first: blocks on the table with blocks
        resting squarely on top of them (within LEVEL_TOLERANCE and STACK_TOLERANCE)."""
        centers = {b: self.block_pose(b)[0] for b in self.blocks}
        out = []
        for bottom, c in centers.items():
            if abs(c[2] - BLOCK_HALF) > LEVEL_TOLERANCE:
                continue
            tower = [bottom]
            while True:
                below = centers[tower[-1]]
                above = [b for b, q in centers.items() if b not in tower
                         and abs(q[2] - below[2] - BLOCK_SIZE) < LEVEL_TOLERANCE
                         and np.linalg.norm(q[:2] - below[:2]) < STACK_TOLERANCE]
                if not above:
                    break
                tower.append(above[0])
            if len(tower) > 1:
                out.append(tower)
        return out

    def released(self) -> bool:
        """No block is held by the gripper."""
        return not any(grasped(self.world, b) for b in self.blocks)

    def _grasp_yaw(self, block: int) -> float:
        """Of the two yaws that close the fingers on a pair of faces, the one whose open hand
        keeps farther from the other blocks (and towers)."""
        center, yaw = self.block_pose(block)
        others = [(q[:2], BLOCK_HALF * np.sqrt(2), q[2] + BLOCK_HALF)
                  for q in (self.block_pose(b)[0] for b in self.blocks if b != block)]
        z = center[2] + GRASP_ABOVE_CENTER
        return max((yaw, yaw + np.pi / 2), key=lambda a: hand_clearance(a, center[:2], z, others))

    def move_block(self, block: int, xy: np.ndarray, level: int, yaw: float,
                   retreat: bool = False) -> Iterator[Waypoint]:
        """Five waypoints putting `block` at `level` (0 = on the table) above xy (m), its faces
        turned to `yaw` (rad, mod 90 deg: the fingers grip a pair of faces); then, if
        `retreat`, straight up: the fingers may still touch the block as they open, and a
        planned move away could sweep it off."""
        name = self.world.names[block]
        center, _ = self.block_pose(block)
        grasp = top_down_near(self._grasp_yaw(block), center[:2])
        z = center[2] + GRASP_ABOVE_CENTER
        pick_allowed = (name, "table")
        yield Waypoint((center[0], center[1], z + LIFT), grasp, "open")
        yield Waypoint((center[0], center[1], z), grasp, "close", "linear", pick_allowed)
        yield Waypoint((center[0], center[1], z + LIFT), grasp, "close", "linear", pick_allowed)
        place_z = BLOCK_HALF + level * BLOCK_SIZE + DROP + GRASP_ABOVE_CENTER
        below = tuple(self.world.names[b] for b in self.blocks
                      if np.linalg.norm(self.block_pose(b)[0][:2] - xy) < STACK_TOLERANCE and b != block)
        place = top_down_near(yaw, xy)
        yield Waypoint((xy[0], xy[1], place_z + LIFT), place, "close")
        yield Waypoint((xy[0], xy[1], place_z), place, "open", "linear", (name, "table") + below)
        if min(self.world.robot.state().finger_positions) < STUCK_FINGERS:
            # The opening fingers now and then stick on the block, held by contacts whose normals
            # turned sideways (stack_blocks v32 seed 0, v17 seed 0): a small turn of the open
            # hand about the vertical breaks them.
            twist = tuple((Rotation.from_euler("z", TWIST) * Rotation.from_quat(place)).as_quat())
            yield Waypoint((xy[0], xy[1], place_z), twist, "open", "linear", (name, "table") + below, recovery=True)
        # A block that slid in the grip on the way can stay wedged on an open finger and leave
        # with the hand (a finger still touched it after opening in all 13 such failures of
        # stack_blocks and condition_block at 20 seeds); closing on it again seats it square
        # between the fingers, and it then comes free (10 of the 13).
        for _ in range(REGRIPS):
            if not touched(self.world, block):
                break
            yield Waypoint((xy[0], xy[1], place_z), place, "close", "linear", (name, "table") + below, recovery=True)
            yield Waypoint((xy[0], xy[1], place_z), place, "open", "linear", (name, "table") + below, recovery=True)
        if retreat:
            yield Waypoint((xy[0], xy[1], place_z + 0.06), place, "open", "linear", (name,) + below)

    def build_tower(self, base_xy: np.ndarray, blocks: list[int], first_level: int = 0) -> Iterator[Waypoint]:
        """Stack `blocks` in order from `first_level` over base_xy, reading the tower as it
        grows; the blocks go square on the one below (yaw 0 on the table)."""
        xy, yaw = np.asarray(base_xy, float), 0.0
        if first_level > 0:
            yaw = self.block_pose(self._top_at(xy))[1]
        for level, block in enumerate(blocks, start=first_level):
            yield from self.move_block(block, xy, level, yaw, retreat=block != blocks[-1])
            # The next block goes onto this one as it landed.
            xy, yaw = self.block_pose(block)[0][:2], self.block_pose(block)[1]

    def _top_at(self, xy: np.ndarray) -> int:
        """The highest block above xy."""
        near = [b for b in self.blocks if np.linalg.norm(self.block_pose(b)[0][:2] - xy) < STACK_TOLERANCE]
        return max(near, key=lambda b: self.block_pose(b)[0][2])

    def nearest_first(self, blocks: list[int], xy: np.ndarray) -> list[int]:
        """The blocks sorted by distance from xy (m): the order the planner stacks them in."""
        return sorted(blocks, key=lambda b: float(np.linalg.norm(self.block_pose(b)[0][:2] - xy)))

    def objects(self) -> list[ObjectInfo]:
        blocks = [self.object_info(f"block_{k}", color=c, rgba=rgba(c), kind="block")
                  for k, c in enumerate(self.colors)]
        if not self.has_zone:
            return blocks
        zone = ObjectInfo("stacking_zone", (float(self.zone[0]), float(self.zone[1]), 0.0005),
                          (2 * ZONE_HALF, 2 * ZONE_HALF, 0.001), attributes={"kind": "stacking_zone"})
        return blocks + [zone]


class StackBlocks(_BlocksTask):
    """Variation v: stack (v // 20) + 2 blocks of colour v % 20 on the stacking zone.

    Four blocks have the target colour, the other three are distractors of other colours.
    """

    name = "stack_blocks"
    variation_count = 60

    @property
    def color(self) -> str:
        return COLOR_NAMES[self.variation % 20]

    @property
    def count(self) -> int:
        return self.variation // 20 + 2

    def block_colors(self) -> list[str]:
        others = [c for c in COLOR_NAMES if c != self.color]
        return [self.color] * 4 + [str(c) for c in self.rng.choice(others, BLOCKS - 4)]

    def instructions(self) -> list[str]:
        n, c = self.count, self.color
        return [f"stack {n} {c} blocks", f"place {n} of the {c} cubes on top of each other",
                f"pick up and set down {n} {c} blocks on top of each other",
                f"build a tall tower out of {n} {c} cubes", f"arrange {n} {c} blocks in a vertical stack on the table",
                f"set {n} {c} cubes on top of each other"]

    def success(self) -> bool:
        """A tower of exactly `count` target-colour blocks stands on the zone; nothing is held."""
        def on_zone(tower: list[int]) -> bool:
            return bool(np.all(np.abs(self.block_pose(tower[0])[0][:2] - self.zone) < ZONE_HALF))

        return self.released() and any(
            on_zone(t) and len(t) == self.count and all(self.colors[self.blocks.index(b)] == self.color for b in t)
            for t in self.towers()
        )

    def expert(self) -> Iterator[Waypoint]:
        # The target blocks nearest the zone, nearest first.
        targets = self.nearest_first([b for b, c in zip(self.blocks, self.colors) if c == self.color], self.zone)
        yield from self.build_tower(self.zone, targets[: self.count])


CONDITION_COLORS = tuple(c for c in COLOR_NAMES if c not in ("black", "white"))


class ConditionBlock(_BlocksTask):
    """Novel: a tower of `count` blocks of a colour, plus the black block if there is one.

    Variation v: colour CONDITION_COLORS[v % 18], count 2 + (v // 18) % 2, a black block
    present for v < 36 (18 x 2 x 2 = 72 variations, the paper's count). Three blocks have the
    target colour; the tower grows on the one nearest the table's middle (TABLE_MIDDLE_XY). No
    stacking zone is marked.
    """

    name = "condition_block"
    variation_count = 72
    has_zone = False  # the tower may stand anywhere

    @property
    def color(self) -> str:
        return CONDITION_COLORS[self.variation % 18]

    @property
    def count(self) -> int:
        return 2 + (self.variation // 18) % 2

    @property
    def has_black(self) -> bool:
        return self.variation < 36

    def block_colors(self) -> list[str]:
        others = [c for c in CONDITION_COLORS if c != self.color]
        black = ["black"] if self.has_black else []
        return [self.color] * 3 + black + [str(c) for c in self.rng.choice(others, BLOCKS - 3 - len(black))]

    def instructions(self) -> list[str]:
        n, c = self.count, self.color
        return [f"build a tall tower out of {n} {c} cubes, and add a black block if it exists",
                f"stack {n} {c} blocks, then put the black block on top if there is one",
                f"make a tower of {n} {c} cubes and, if a black cube exists, add it to the tower"]

    def wanted(self) -> list[str]:
        """The tower's colours, sorted."""
        return sorted([self.color] * self.count + (["black"] if self.has_black else []))

    def success(self) -> bool:
        """A tower of exactly the wanted blocks (any order) stands anywhere; nothing is held."""
        return self.released() and any(
            sorted(self.colors[self.blocks.index(b)] for b in t) == self.wanted() for t in self.towers()
        )

    def tower_blocks(self) -> list[int]:
        """The tower's blocks, bottom first: `count` target blocks nearest TABLE_MIDDLE_XY,
        nearest first, then the black one if there is one."""
        targets = self.nearest_first([b for b, c in zip(self.blocks, self.colors) if c == self.color],
                                     np.asarray(TABLE_MIDDLE_XY))
        return targets[:self.count] + [b for b, c in zip(self.blocks, self.colors) if c == "black"]

    def expert(self) -> Iterator[Waypoint]:
        base, *rest = self.tower_blocks()
        yield from self.build_tower(self.block_pose(base)[0][:2], rest, first_level=1)
