"""Cup tasks: stack_cups and place_cups (base), stack_cups_blocks (novel).

A cup is one rigid body: a round bottom and eight walls leaning outwards (a tapered
octagon), so that cups nest when their octagons line up. The expert grips a cup from above
across two opposite walls, near the rim, and sets cups down with their octagons aligned
to the cup below. Five keyposes a cup (above, grasp, lift, above the goal, lower and
release), and one more between cups: straight up out of the rim.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from ..world.world import World
from .assets import (
    COLOR_NAMES, NEAR_GRASP_X, Box, Cylinder, add_rigid, grasped, hand_clearance, rgba, scatter, top_down_near,
)
from .base import ObjectInfo, Task, TaskKind, Waypoint

CUP_BOTTOM_APOTHEM = 0.016  # m, wall mid-surface at the bottom
CUP_TOP_APOTHEM = 0.026  # m, at the rim: 5.6 cm across, 8 mm inside each open finger
CUP_HEIGHT = 0.07
CUP_WALL = 0.004
CUP_BASE = 0.005  # m: thickness of the bottom
CUP_SIDES = 8
CUP_ORIGIN_Z = 0.025  # m above the bottom: the body's origin, near its centre of mass
WALL_LIFT = 0.002  # m: the leaning walls' lower corners stay off the table (only the bottom touches it)
TAPER = (CUP_TOP_APOTHEM - CUP_BOTTOM_APOTHEM) / CUP_HEIGHT
# A cup resting in an aligned cup of the same shape sits this much higher (its bottom meets
# the lower cup's walls where they are a wall's thickness wider).
NEST_RISE = CUP_WALL / TAPER
GRASP_BELOW_RIM = 0.02  # m: the palm stays 1.5 cm above the rim, the fingertips 3 cm below it
DROP = 0.005  # m above its resting height at which a cup is let go
# Nested cups touch wall to wall, so a millimetre off centre holds a cup 7 mm higher: a cup
# goes into another from just above the rim and falls the rest of the way, centring itself.
NEST_DROP = 0.025
LIFT = 0.12  # m
SECTOR = 2 * np.pi / CUP_SIDES  # rad between two walls: the cup looks the same turned by it


def cup_parts(color: str) -> tuple[Box | Cylinder, ...]:
    """The bottom and CUP_SIDES walls, origin CUP_ORIGIN_Z above the bottom's centre."""
    tilt = float(np.arctan(TAPER))
    # As wide as the octagon's outer face at the bottom: no corner sticks out anywhere (one
    # would stop a cup nesting), leaving slits of at most 2.5 mm at the rim's corners.
    half_width = (CUP_BOTTOM_APOTHEM + CUP_WALL / 2) * np.tan(np.pi / CUP_SIDES)
    mid_apothem = (CUP_BOTTOM_APOTHEM + CUP_TOP_APOTHEM) / 2
    wall_rgba = rgba(color)
    bottom_rgba = tuple(0.7 * c for c in wall_rgba[:3]) + (1.0,)
    walls = tuple(
        Box((CUP_WALL / 2, half_width, CUP_HEIGHT / np.cos(tilt) / 2),
            (mid_apothem * np.cos(a), mid_apothem * np.sin(a), CUP_HEIGHT / 2 + WALL_LIFT - CUP_ORIGIN_Z), wall_rgba,
            rpy=(0.0, tilt, float(a)))
        for a in np.arange(CUP_SIDES) * SECTOR
    )
    bottom = Cylinder(CUP_BOTTOM_APOTHEM + CUP_WALL / 2, CUP_BASE, (0, 0, CUP_BASE / 2 - CUP_ORIGIN_Z), bottom_rgba)
    return (bottom,) + walls


def add_cup(world: World, name: str, color: str, xy: np.ndarray, yaw: float, bottom_z: float = 0.0) -> int:
    """A free cup standing with its bottom at bottom_z (m, base frame)."""
    body = add_rigid(world, name, cup_parts(color), (*xy, bottom_z + CUP_ORIGIN_Z), yaw=yaw, mass=0.08, friction=1.0)
    # Each finger touches a leaning wall at one point of its rim: without torsional friction
    # the cup swings about the finger axis while carried (measured: 5.5 mm off at the bottom
    # after one move, 0.8 mm with it).
    p.changeDynamics(body, -1, spinningFriction=1.0, physicsClientId=world.client)
    return body


class _CupsTask(Task):
    """Cups on the table and the expert's cup moves."""

    kind = TaskKind.GRASPING

    def add_cups(self, colors: list[str], spots: list[np.ndarray]) -> None:
        self.cup_colors = list(colors)
        self.cups = {c: add_cup(self.world, f"cup_{c}", c, xy, float(self.rng.uniform(0, SECTOR)))
                     for c, xy in zip(colors, spots)}

    def cup_pose(self, color: str) -> tuple[np.ndarray, float]:
        """The cup's bottom centre (m, base frame) and yaw (rad)."""
        pos, orn = p.getBasePositionAndOrientation(self.cups[color], physicsClientId=self.world.client)
        rot = Rotation.from_quat(orn)
        return np.asarray(pos) - rot.apply([0.0, 0.0, CUP_ORIGIN_Z]), float(rot.as_euler("xyz")[2])

    def table_objects(self, exclude: str) -> list[tuple[np.ndarray, float, float]]:
        """The things on the table the open hand must clear: (xy, radius, top z), m."""
        rim = (CUP_TOP_APOTHEM + CUP_WALL) / np.cos(np.pi / CUP_SIDES)
        return [(b[:2], rim, b[2] + CUP_HEIGHT) for b in (self.cup_pose(c)[0] for c in self.cups if c != exclude)]

    def _grasp_yaw(self, color: str) -> float:
        """Of the hand yaws that close the fingers across two walls, the one whose open hand
        keeps farthest from the other things on the table."""
        bottom, yaw = self.cup_pose(color)
        others = self.table_objects(color)
        z = bottom[2] + CUP_HEIGHT - GRASP_BELOW_RIM
        # Walls face yaw + k * SECTOR; the finger axis is the hand yaw + 90 deg, so every
        # k * SECTOR from the cup's yaw is a grasp (four distinct ones: the fingers are alike).
        return max((yaw + k * SECTOR for k in range(CUP_SIDES // 2)),
                   key=lambda a: hand_clearance(a, bottom[:2], z, others))

    def pick(self, color: str) -> Iterator[Waypoint]:
        """Above the cup, grasp near the rim, lift."""
        bottom, _ = self.cup_pose(color)
        grasp = top_down_near(self._grasp_yaw(color), bottom[:2])
        z = bottom[2] + CUP_HEIGHT - GRASP_BELOW_RIM
        allowed = (f"cup_{color}", "table")
        yield Waypoint((bottom[0], bottom[1], z + 0.1), grasp, "open")
        yield Waypoint((bottom[0], bottom[1], z), grasp, "close", "linear", allowed)
        yield Waypoint((bottom[0], bottom[1], z + LIFT), grasp, "close", "linear", allowed)

    def place(self, color: str, xy: np.ndarray, bottom_z: float, yaw: float,
              allowed: tuple[str, ...] = (), drop: float = DROP, retreat: bool = False) -> Iterator[Waypoint]:
        """Above the goal, then lower the held cup until its bottom is `drop` above bottom_z and
        let go, its octagon turned to `yaw` (mod SECTOR); then, if `retreat`, straight up (the
        open fingers still hug the rim: a planned move away could sweep the cup along).
        Reads the held cup's offset in the hand."""
        state = self.world.robot.state()
        bottom, cup_yaw = self.cup_pose(color)
        hand_x = Rotation.from_quat(state.ee_orientation).apply([1.0, 0.0, 0.0])  # top_down: (cos yaw, sin yaw, 0)
        hand_yaw = float(np.arctan2(hand_x[1], hand_x[0]))
        # The hand yaw that turns the cup by a multiple of SECTOR onto `yaw`, nearest the current one.
        turn = (yaw - cup_yaw + SECTOR / 2) % SECTOR - SECTOR / 2
        hand = top_down_near(hand_yaw + turn, xy)
        offset = Rotation.from_euler("z", turn).apply(state.ee_position - bottom)
        goal = np.array([xy[0], xy[1], bottom_z + drop]) + offset
        yield Waypoint(tuple(goal + [0.0, 0.0, 0.08]), hand, "close")
        # The cup swings in the hand on the way (a few mm): where it hangs now decides where
        # the hand goes down.
        bottom, _ = self.cup_pose(color)
        goal = np.array([xy[0], xy[1], bottom_z + drop]) + self.world.robot.state().ee_position - bottom
        yield Waypoint(tuple(goal), hand, "open", "linear", (f"cup_{color}",) + allowed)
        if retreat:
            yield Waypoint(tuple(goal + [0.0, 0.0, 0.06]), hand, "open", "linear", (f"cup_{color}",) + allowed)

    def stacked_on(self, base: str, others: list[str]) -> bool:
        """The other cups rest in the base cup (centred on it, higher), none held."""
        bottom, _ = self.cup_pose(base)
        for c in others:
            b, _ = self.cup_pose(c)
            if np.linalg.norm(b[:2] - bottom[:2]) > 0.015 or b[2] < bottom[2] + NEST_RISE / 2:
                return False
            if grasped(self.world, self.cups[c]):
                return False
        return True

    def others_in_order(self, base: str) -> list[str]:
        """The cups other than `base`, the one nearest it first (the planner's order)."""
        center = self.cup_pose(base)[0][:2]
        return sorted((c for c in self.cup_colors if c != base),
                      key=lambda c: float(np.linalg.norm(self.cup_pose(c)[0][:2] - center)))

    def stack_on(self, base: str) -> Iterator[Waypoint]:
        """The other cups, one by one, into the base cup."""
        stack = [f"cup_{base}"]  # the held cup may touch the cups it goes into
        others = self.others_in_order(base)
        for c in others:
            yield from self.pick(c)
            bottom, yaw = self.cup_pose(base)
            yield from self.place(c, bottom[:2], bottom[2] + len(stack) * NEST_RISE, yaw, tuple(stack), NEST_DROP,
                                  retreat=c != others[-1])
            stack.append(f"cup_{c}")

    def objects(self) -> list[ObjectInfo]:
        return [self.object_info(f"cup_{c}", color=c, rgba=rgba(c), kind="cup") for c in self.cup_colors]


class StackCups(_CupsTask):
    """Variation v: stack the other two cups on the cup of colour v."""

    name = "stack_cups"
    variation_count = len(COLOR_NAMES)

    @property
    def target(self) -> str:
        return COLOR_NAMES[self.variation]

    def build(self) -> None:
        self.add_cups(self.colors(), scatter(self.rng, 3, 0.14, x=NEAR_GRASP_X))

    def colors(self) -> list[str]:
        """The three cups' colours, the target's first."""
        others = self.rng.choice([c for c in COLOR_NAMES if c != self.target], 2, replace=False)
        return [self.target] + [str(c) for c in others]

    def instructions(self) -> list[str]:
        c = self.target
        return [f"stack the other cups on top of the {c} cup", f"put the remaining two cups on top of the {c} cup",
                f"pick up and set the cups down into the {c} cup",
                f"create a stack of cups with the {c} cup as its base"]

    def success(self) -> bool:
        return self.stacked_on(self.target, [c for c in self.cup_colors if c != self.target])

    def expert(self) -> Iterator[Waypoint]:
        yield from self.stack_on(self.target)


WELL_INNER_HALF = 0.028  # m: 6 mm around a cup's bottom at its corners
WELL_WALL = 0.006
WELL_HEIGHT = 0.015
WELL_SPACING = 0.09
HOLDER_PLATE = (0.045, 0.14, 0.005)  # half extents, m
HOLDER_RGBA = (0.45, 0.32, 0.2, 1.0)
WELLS = 3


def holder_parts() -> tuple[Box, ...]:
    """A plate with a row of WELLS square wells along its local y; origin at the plate's bottom centre."""
    plate_top = 2 * HOLDER_PLATE[2]
    parts = [Box(HOLDER_PLATE, (0, 0, HOLDER_PLATE[2]), HOLDER_RGBA)]
    mid = WELL_INNER_HALF + WELL_WALL / 2
    long = WELL_INNER_HALF + WELL_WALL
    z = plate_top + WELL_HEIGHT / 2
    for y in (np.arange(WELLS) - (WELLS - 1) / 2) * WELL_SPACING:
        parts += [Box((WELL_WALL / 2, long, WELL_HEIGHT / 2), (sx * mid, y, z), HOLDER_RGBA) for sx in (-1, 1)]
        parts += [Box((WELL_INNER_HALF, WELL_WALL / 2, WELL_HEIGHT / 2), (0, y + sy * mid, z), HOLDER_RGBA)
                  for sy in (-1, 1)]
    return tuple(parts)


class PlaceCups(_CupsTask):
    """Variation v: place v + 1 of the three cups into the wells of the cup holder."""

    name = "place_cups"
    variation_count = WELLS

    @property
    def count(self) -> int:
        return self.variation + 1

    def build(self) -> None:
        center = np.array([self.rng.uniform(0.5, 0.56), self.rng.uniform(-0.06, 0.06)])
        self.holder_yaw = float(self.rng.uniform(-0.3, 0.3))
        add_rigid(self.world, "cup_holder", holder_parts(), (*center, 0.0), yaw=self.holder_yaw)
        along = np.array([-np.sin(self.holder_yaw), np.cos(self.holder_yaw)])
        self.wells = [center + y * along for y in (np.arange(WELLS) - (WELLS - 1) / 2) * WELL_SPACING]
        ends = [center + t * HOLDER_PLATE[1] * along for t in np.linspace(-1, 1, 5)]
        colors = [str(c) for c in self.rng.choice(COLOR_NAMES, 3, replace=False)]
        self.add_cups(colors, scatter(self.rng, 3, 0.14, x=(NEAR_GRASP_X[0], 0.5), y=(-0.24, 0.24), avoid=ends,
                                      avoid_gap=0.12))

    def instructions(self) -> list[str]:
        n = self.count
        cups = "cup" if n == 1 else "cups"
        return [f"place {n} {cups} on the cup holder", f"put {n} {cups} on the cup holder",
                f"pick up {n} {cups} and place them on the holder"]

    def seated(self, color: str) -> bool:
        """The cup stands upright in one of the wells, on the plate."""
        bottom, _ = self.cup_pose(color)
        orn = p.getBasePositionAndOrientation(self.cups[color], physicsClientId=self.world.client)[1]
        upright = Rotation.from_quat(orn).apply([0.0, 0.0, 1.0])[2] > 0.98
        in_well = min(np.linalg.norm(bottom[:2] - w) for w in self.wells) < 0.008
        return bool(upright and in_well and abs(bottom[2] - 2 * HOLDER_PLATE[2]) < 0.005)

    def success(self) -> bool:
        """Exactly `count` cups stand in the wells; the gripper holds none."""
        seated = [c for c in self.cup_colors if self.seated(c)]
        return len(seated) == self.count and not any(grasped(self.world, self.cups[c]) for c in self.cup_colors)

    def cups_in_order(self) -> list[str]:
        """The `count` cups nearest the holder's centre, nearest first (the planner's choice)."""
        center = np.mean(self.wells, axis=0)
        cups = sorted(self.cup_colors, key=lambda c: float(np.linalg.norm(self.cup_pose(c)[0][:2] - center)))
        return cups[:self.count]

    def expert(self) -> Iterator[Waypoint]:
        # The cups nearest the holder's centre go into the wells in the planner's order: the
        # middle one, then the robot's right (-y), then its left.
        wells = [self.wells[1]] + sorted((self.wells[0], self.wells[2]), key=lambda w: float(w[1]))
        for k, (color, well) in enumerate(zip(self.cups_in_order(), wells)):
            yield from self.pick(color)
            yield from self.place(color, well, 2 * HOLDER_PLATE[2], self.holder_yaw, ("cup_holder",),
                                  retreat=k < self.count - 1)

    def objects(self) -> list[ObjectInfo]:
        # Its wells as the detector's compartments, named by increasing y (the robot's left is +y).
        pitch = 2 * (WELL_INNER_HALF + WELL_WALL)
        wells = [ObjectInfo(f"cup_holder/well_{name}", (float(xy[0]), float(xy[1]), 2 * HOLDER_PLATE[2] + WELL_HEIGHT / 2),
                            (pitch, pitch, WELL_HEIGHT), attributes={"kind": "well", "placement": name})
                 for name, xy in zip(("right", "middle", "left"), sorted(self.wells, key=lambda w: float(w[1])))]
        return super().objects() + [self.object_info("cup_holder", kind="cup_holder")] + wells


PILE_BLOCK_HALF = 0.015  # m


class StackCupsBlocks(StackCups):
    """Novel: the target cup is the one of the most common colour in a pile of blocks (two
    blocks of the target's colour, one of each other cup's)."""

    name = "stack_cups_blocks"

    def build(self) -> None:
        colors = self.colors()
        *spots, pile = scatter(self.rng, 4, 0.15, x=NEAR_GRASP_X)
        self.add_cups(colors, spots)
        block_colors = [self.target] + colors
        self.rng.shuffle(block_colors)
        self.pile_colors = block_colors
        # A loose 2 x 2 pile, turned at random.
        turn = self.rng.uniform(0, np.pi / 2)
        grid = np.array([[-1, -1], [-1, 1], [1, -1], [1, 1]]) * (PILE_BLOCK_HALF + 0.006)
        offsets = grid @ np.array([[np.cos(turn), np.sin(turn)], [-np.sin(turn), np.cos(turn)]])
        self.pile = [pile + o for o in offsets]
        for k, (color, xy) in enumerate(zip(block_colors, self.pile)):
            orn = Rotation.from_euler("z", turn + self.rng.uniform(-0.3, 0.3)).as_quat()
            self.world.add_box(f"block_{k}", (PILE_BLOCK_HALF,) * 3, (*xy, PILE_BLOCK_HALF), rgba(color),
                               mass=0.03, orientation=orn)

    def table_objects(self, exclude: str) -> list[tuple[np.ndarray, float, float]]:
        return super().table_objects(exclude) + [(xy, PILE_BLOCK_HALF * np.sqrt(2), 2 * PILE_BLOCK_HALF)
                                                 for xy in self.pile]

    def instructions(self) -> list[str]:
        return ["identify the most common color in the block pile, and stack the other cups on the cup that "
                "matches that color",
                "find the colour most of the blocks share and stack the other cups on the cup of that colour",
                "stack the cups on the cup whose color is the most common among the blocks"]

    def objects(self) -> list[ObjectInfo]:
        return super().objects() + [self.object_info(f"block_{k}", color=c, rgba=rgba(c), kind="block")
                                    for k, c in enumerate(self.pile_colors)]
