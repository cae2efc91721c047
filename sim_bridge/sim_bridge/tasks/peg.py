"""insert_onto_square_peg (base): put the square ring on the spoke of the named colour.

The ring is a square frame of four walls (one rigid body) lying on the table; a base holds
three square spokes of distinct colours. The expert grips the ring's wall nearest the robot
from above, carries it over the spoke and lets it drop around it.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from .assets import COLOR_NAMES, Box, add_rigid, rgba, scatter
from .base import ObjectInfo, Task, TaskKind, Waypoint, top_down

RING_INNER_HALF = 0.035  # m: half the hole's side
# m: the wall's thickness, which the fingers close on: thick enough that the closing fingers
# (2.9 cm in the first control period) reach it in one period, as the expert expects.
RING_WALL = 0.03
RING_HALF_HEIGHT = 0.0125
RING_RGBA = (0.85, 0.85, 0.85, 1.0)
SPOKE_HALF = 0.008  # m: half a spoke's side
SPOKE_HEIGHT = 0.07  # m above the base plate
SPOKE_SPACING = 0.13  # m: the ring's outer edge stays 5 cm clear of the next spoke
BASE_HALF = (0.035, 0.18, 0.005)
BASE_RGBA = (0.35, 0.25, 0.18, 1.0)
SPOKES = 3
GRASP_ABOVE_CENTER = 0.004  # m: fingertips stay ~5 mm above the table
# m from the ring's bottom up to the spoke's top when let go: the spoke is already in the
# hole and the fingertips are just above the spoke's top, beside it.
DROP_BELOW_SPOKE_TOP = 0.005
ENGAGED = 0.01  # m of spoke inside the hole that counts as "on the spoke"
LIFT = 0.14  # m, clears the spokes


def ring() -> tuple[Box, ...]:
    """Four walls around a square hole, origin at the ring's centre."""
    mid = RING_INNER_HALF + RING_WALL / 2
    long = RING_INNER_HALF + RING_WALL
    return (
        Box((RING_WALL / 2, long, RING_HALF_HEIGHT), (mid, 0, 0), RING_RGBA),
        Box((RING_WALL / 2, long, RING_HALF_HEIGHT), (-mid, 0, 0), RING_RGBA),
        Box((RING_INNER_HALF, RING_WALL / 2, RING_HALF_HEIGHT), (0, mid, 0), RING_RGBA),
        Box((RING_INNER_HALF, RING_WALL / 2, RING_HALF_HEIGHT), (0, -mid, 0), RING_RGBA),
    )


SPOKE_OFFSETS = (np.arange(SPOKES) - (SPOKES - 1) / 2) * SPOKE_SPACING  # m along the base's local y


def spokes(colors: list[str]) -> tuple[Box, ...]:
    """A base plate with a row of spokes along its local y, origin at the plate's bottom centre."""
    plate = Box(BASE_HALF, (0, 0, BASE_HALF[2]), BASE_RGBA)
    return (plate,) + tuple(
        Box((SPOKE_HALF, SPOKE_HALF, SPOKE_HEIGHT / 2), (0, y, 2 * BASE_HALF[2] + SPOKE_HEIGHT / 2), rgba(c))
        for c, y in zip(colors, SPOKE_OFFSETS)
    )


class InsertOntoSquarePeg(Task):
    """Variation v: the target spoke's colour is colour v; the other two are sampled."""

    name = "insert_onto_square_peg"
    kind = TaskKind.GRASPING
    variation_count = len(COLOR_NAMES)

    @property
    def color(self) -> str:
        return COLOR_NAMES[self.variation]

    def build(self) -> None:
        others = [str(c) for c in self.rng.choice([c for c in COLOR_NAMES if c != self.color], SPOKES - 1,
                                                   replace=False)]
        self.colors = [self.color] + others
        self.rng.shuffle(self.colors)
        base_xy = np.array([self.rng.uniform(0.5, 0.56), self.rng.uniform(-0.04, 0.06)])
        yaw = float(self.rng.uniform(-0.3, 0.3))
        add_rigid(self.world, "spokes", spokes(self.colors), (*base_xy, 0.0), yaw=yaw)
        along = np.array([-np.sin(yaw), np.cos(yaw)])
        self.spoke_xy = {c: base_xy + y * along for c, y in zip(self.colors, SPOKE_OFFSETS)}
        self.spoke_top = 2 * BASE_HALF[2] + SPOKE_HEIGHT
        # Points 4.5 cm apart along the plate stand for it: 14 cm from each keeps the ring's
        # corners (9.2 cm from its centre) >= 1 cm clear of the plate's edge between them.
        plate = [base_xy + t * BASE_HALF[1] * along for t in np.linspace(-1, 1, 9)]
        ring_xy = scatter(self.rng, 1, 0.0, x=(0.34, 0.46), y=(-0.22, 0.1), avoid=plate, avoid_gap=0.14)[0]
        self.ring = add_rigid(self.world, "ring", ring(), (*ring_xy, RING_HALF_HEIGHT),
                              yaw=float(self.rng.uniform(-np.pi / 4, np.pi / 4)), mass=0.05, friction=1.0)

    def instructions(self) -> list[str]:
        c = self.color
        return [f"put the ring on the {c} spoke", f"slide the ring onto the {c} colored spoke",
                f"place the ring onto the {c} spoke"]

    def ring_pose(self) -> tuple[np.ndarray, Rotation]:
        pos, orn = p.getBasePositionAndOrientation(self.ring, physicsClientId=self.world.client)
        return np.asarray(pos), Rotation.from_quat(orn)

    def success(self) -> bool:
        """The target spoke passes through the ring's hole: the ring is around it, its bottom
        at least ENGAGED below the spoke's top."""
        pos, _ = self.ring_pose()
        around = np.linalg.norm(pos[:2] - self.spoke_xy[self.color]) < RING_INNER_HALF - SPOKE_HALF
        return bool(around and pos[2] - RING_HALF_HEIGHT < self.spoke_top - ENGAGED)

    def expert(self) -> Iterator[Waypoint]:
        center, rot = self.ring_pose()
        # The wall nearest the robot; the fingers close across it.
        normals = [rot.apply(n) for n in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0))]
        mid = RING_INNER_HALF + RING_WALL / 2
        grasp_xy = min((center + mid * n for n in normals), key=lambda g: float(np.linalg.norm(g[:2])))[:2]
        radial = grasp_xy - center[:2]
        grasp = top_down(float(np.arctan2(radial[1], radial[0])) - np.pi / 2)
        z = center[2] + GRASP_ABOVE_CENTER
        low = ("ring", "table")
        yield Waypoint((*grasp_xy, z + 0.1), grasp, "open")
        yield Waypoint((*grasp_xy, z), grasp, "close", "linear", low)
        yield Waypoint((*grasp_xy, z + LIFT), grasp, "close", "linear", low)
        # Where the ring sits in the hand now decides where the hand goes.
        ee = self.world.robot.state().ee_position
        offset = ee - self.ring_pose()[0]
        target = np.array([*self.spoke_xy[self.color], self.spoke_top - DROP_BELOW_SPOKE_TOP + RING_HALF_HEIGHT])
        yield Waypoint(tuple(target + offset + [0, 0, 0.06]), grasp, "close")
        yield Waypoint(tuple(target + offset), grasp, "open", "linear", ("spokes",))

    def objects(self) -> list[ObjectInfo]:
        spokes_info = [
            ObjectInfo(f"spoke_{c}", (float(xy[0]), float(xy[1]), 2 * BASE_HALF[2] + SPOKE_HEIGHT / 2),
                       (2 * SPOKE_HALF, 2 * SPOKE_HALF, SPOKE_HEIGHT), color=c, rgba=rgba(c),
                       attributes={"kind": "spoke"})
            for c, xy in self.spoke_xy.items()
        ]
        return [self.object_info("ring", kind="ring"), self.object_info("spokes", kind="peg_base")] + spokes_info
