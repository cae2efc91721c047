"""place_wine_at_rack_location (base): put the wine bottle into the named slot of the rack.

The rack is a row of three upright slots (left, middle, right as the robot sees them). RLBench's
rack holds the bottle lying down; here it goes in standing, which keeps the grasp top-down.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from .assets import Box, add_cylinder, add_rigid, grasped, scatter
from .base import ObjectInfo, Task, TaskKind, Waypoint, top_down

SLOTS = ("left", "middle", "right")  # +y first: the robot's left
BOTTLE_RADIUS = 0.03  # m: 6 cm across, inside the open gripper's 7.2 cm
BOTTLE_LENGTH = 0.22
BOTTLE_RGBA = (0.1, 0.35, 0.15, 1.0)
SLOT_INNER_HALF = 0.042  # m: 1.2 cm around the bottle
SLOT_WALL = 0.008
SLOT_DEPTH = 0.07
RACK_PLATE = 0.008  # m: the bottom's thickness
RACK_RGBA = (0.5, 0.33, 0.2, 1.0)
GRASP_BELOW_TOP = 0.025  # m
DROP = 0.005  # m above the rack's bottom at which the bottle is let go
LIFT = 0.1  # m: with the bottle's bottom 0.1 m up, it clears the rack's walls


def rack() -> tuple[Box, ...]:
    """Three slots in a row along the local y axis (+y = 'left'), origin at the bottom centre."""
    pitch = 2 * SLOT_INNER_HALF + SLOT_WALL
    half_x = SLOT_INNER_HALF + SLOT_WALL
    half_y = 1.5 * pitch + SLOT_WALL / 2
    z = RACK_PLATE + SLOT_DEPTH / 2
    parts = [Box((half_x, half_y, RACK_PLATE / 2), (0, 0, RACK_PLATE / 2), RACK_RGBA)]
    parts += [Box((SLOT_WALL / 2, half_y, SLOT_DEPTH / 2), (s * (half_x - SLOT_WALL / 2), 0, z), RACK_RGBA)
              for s in (-1, 1)]
    parts += [Box((half_x, SLOT_WALL / 2, SLOT_DEPTH / 2), (0, y, z), RACK_RGBA)
              for y in (np.arange(4) - 1.5) * pitch]
    return tuple(parts)


class PlaceWineAtRackLocation(Task):
    """Variation v: the bottle goes into slot SLOTS[v]."""

    name = "place_wine_at_rack_location"
    kind = TaskKind.GRASPING
    variation_count = len(SLOTS)

    @property
    def slot(self) -> str:
        return SLOTS[self.variation]

    def build(self) -> None:
        center = np.array([self.rng.uniform(0.5, 0.56), self.rng.uniform(0.0, 0.1)])
        yaw = float(self.rng.uniform(-0.2, 0.2))
        add_rigid(self.world, "wine_rack", rack(), (*center, 0.0), yaw=yaw)
        along = Rotation.from_euler("z", yaw).apply([0.0, 2 * SLOT_INNER_HALF + SLOT_WALL, 0.0])[:2]
        self.slots = {name: center + k * along for name, k in zip(SLOTS, (1, 0, -1))}
        ends = [center + k * along for k in (-1.5, 0, 1.5)]
        xy = scatter(self.rng, 1, 0.0, x=(0.34, 0.46), y=(-0.22, 0.0), avoid=ends, avoid_gap=0.16)[0]
        self.bottle = add_cylinder(self.world, "wine_bottle", BOTTLE_RADIUS, BOTTLE_LENGTH, (*xy, BOTTLE_LENGTH / 2),
                                   BOTTLE_RGBA, mass=0.15, friction=1.2)
        # Torsional friction at the finger contacts: the tall bottle must not swing in the grasp.
        p.changeDynamics(self.bottle, -1, spinningFriction=1.0, physicsClientId=self.world.client)

    def instructions(self) -> list[str]:
        s = self.slot
        return [f"stack the wine bottle to the {s} of the rack", f"put the wine bottle in the {s} slot of the rack",
                f"place the bottle of wine in the {s} of the wine rack"]

    def bottle_pose(self) -> tuple[np.ndarray, Rotation]:
        pos, orn = p.getBasePositionAndOrientation(self.bottle, physicsClientId=self.world.client)
        return np.asarray(pos), Rotation.from_quat(orn)

    def success(self) -> bool:
        """The bottle stands in the named slot and the gripper has let go."""
        pos, rot = self.bottle_pose()
        upright = rot.apply([0.0, 0.0, 1.0])[2] > 0.95
        in_slot = np.linalg.norm(pos[:2] - self.slots[self.slot]) < SLOT_INNER_HALF - BOTTLE_RADIUS + 0.005
        resting = pos[2] - BOTTLE_LENGTH / 2 < RACK_PLATE + 0.01
        return bool(upright and in_slot and resting and not grasped(self.world, self.bottle))

    def expert(self) -> Iterator[Waypoint]:
        pos, _ = self.bottle_pose()
        grasp = top_down(0.0)
        z = pos[2] + BOTTLE_LENGTH / 2 - GRASP_BELOW_TOP
        yield Waypoint((pos[0], pos[1], z + 0.1), grasp, "open")
        yield Waypoint((pos[0], pos[1], z), grasp, "close", "linear", ("wine_bottle",))
        yield Waypoint((pos[0], pos[1], z + LIFT), grasp, "close", "linear", ("wine_bottle", "table"))
        # Where the bottle hangs in the hand now decides where the hand goes.
        offset = self.world.robot.state().ee_position - self.bottle_pose()[0]
        goal = np.array([*self.slots[self.slot], RACK_PLATE + DROP + BOTTLE_LENGTH / 2]) + offset
        yield Waypoint(tuple(goal + [0.0, 0.0, 0.08]), grasp, "close")
        yield Waypoint(tuple(goal), grasp, "open", "linear", ("wine_rack",))

    def objects(self) -> list[ObjectInfo]:
        pitch = 2 * SLOT_INNER_HALF
        slots = [ObjectInfo(f"wine_rack/{name}", (float(xy[0]), float(xy[1]), RACK_PLATE + SLOT_DEPTH / 2),
                            (pitch, pitch, SLOT_DEPTH), attributes={"kind": "rack_slot", "placement": name})
                 for name, xy in self.slots.items()]
        return [self.object_info("wine_bottle", kind="wine_bottle"), self.object_info("wine_rack", kind="wine_rack")
                ] + slots
