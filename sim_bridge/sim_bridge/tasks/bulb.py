"""light_bulb_in (base): take the bulb of the named colour from its holder, put it into the
lamp's socket and screw it in.

Two bulbs stand on holders beside a lamp whose top is a square socket. As for the jar lid,
screwing is measured, not assumed: the bulb has to sit in the socket and be turned there
clockwise (seen from above) by the wrist (ScrewMonitor).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as p

from .assets import COLOR_NAMES, Box, ScrewMonitor, add_cylinder, add_rigid, rgba, scatter
from .base import ObjectInfo, Task, TaskKind, Waypoint, top_down

BULB_RADIUS = 0.016
BULB_LENGTH = 0.06
HOLDER_RADIUS = 0.025
HOLDER_HEIGHT = 0.02
LAMP_HALF = (0.04, 0.04, 0.03)  # the lamp's body, m
SOCKET_INNER_HALF = 0.02  # m: 4 mm around the bulb
SOCKET_WALL = 0.006
SOCKET_DEPTH = 0.025
LAMP_RGBA = (0.3, 0.3, 0.32, 1.0)
SOCKET_RGBA = (0.75, 0.7, 0.45, 1.0)
GRASP_BELOW_TOP = 0.015  # m: the fingertips stay above the socket's rim
SEAT_CLEARANCE = 0.002  # m above the socket's floor at which the expert holds the bulb
SCREW_TURN = np.pi / 2  # rad the expert turns the bulb
SCREW_NEEDED = 1.0  # rad of turn that screws it in
GRASP_YAW = np.pi / 4  # a round bulb: start a quarter turn anticlockwise (see jars.py)
LIFT = 0.12  # m


def lamp() -> tuple[Box, ...]:
    """The lamp's body and its socket, origin at the body's bottom centre."""
    top = 2 * LAMP_HALF[2]
    mid = SOCKET_INNER_HALF + SOCKET_WALL / 2
    long = SOCKET_INNER_HALF + SOCKET_WALL
    z = top + SOCKET_DEPTH / 2
    return (
        Box(LAMP_HALF, (0, 0, LAMP_HALF[2]), LAMP_RGBA),
        *(Box((SOCKET_WALL / 2, long, SOCKET_DEPTH / 2), (s * mid, 0, z), SOCKET_RGBA) for s in (-1, 1)),
        *(Box((SOCKET_INNER_HALF, SOCKET_WALL / 2, SOCKET_DEPTH / 2), (0, s * mid, z), SOCKET_RGBA) for s in (-1, 1)),
    )


class LightBulbIn(Task):
    """Variation v: screw in the bulb of colour v; the other bulb's colour is sampled."""

    name = "light_bulb_in"
    kind = TaskKind.GRASPING
    variation_count = len(COLOR_NAMES)

    @property
    def color(self) -> str:
        return COLOR_NAMES[self.variation]

    def build(self) -> None:
        other = str(self.rng.choice([c for c in COLOR_NAMES if c != self.color]))
        self.colors = [self.color, other]
        self.lamp_xy = np.array([self.rng.uniform(0.46, 0.54), self.rng.uniform(-0.06, 0.06)])
        add_rigid(self.world, "lamp", lamp(), (*self.lamp_xy, 0.0), yaw=float(self.rng.uniform(-0.3, 0.3)))
        # Far enough from the lamp and each other that the open hand clears them at any yaw.
        spots = scatter(self.rng, 2, 0.15, avoid=[self.lamp_xy], avoid_gap=0.15)
        self.bulbs = {}
        for color, xy in zip(self.colors, spots):
            # The holder has its bulb's colour: "the light bulb from the red holder".
            add_cylinder(self.world, f"holder_{color}", HOLDER_RADIUS, HOLDER_HEIGHT, (*xy, HOLDER_HEIGHT / 2),
                         rgba(color))
            self.bulbs[color] = add_cylinder(self.world, f"bulb_{color}", BULB_RADIUS, BULB_LENGTH,
                                             (*xy, HOLDER_HEIGHT + BULB_LENGTH / 2), rgba(color), mass=0.03,
                                             friction=1.2)
        self.socket_floor = 2 * LAMP_HALF[2]
        self.screw = ScrewMonitor(self.world, self.bulbs[self.color], self.lamp_xy,
                                  self.socket_floor + BULB_LENGTH / 2, radius=0.006, height_tolerance=0.006)

    def instructions(self) -> list[str]:
        c = self.color
        return [f"screw in the {c} light bulb", f"screw the light bulb from the {c} holder into the lamp",
                f"pick up the {c} light bulb and screw it into the lamp",
                f"put the {c} light bulb into the lamp and screw it in"]

    def success(self) -> bool:
        """The bulb sits in the socket and has been screwed in."""
        return self.screw.seated() and self.screw.turned >= SCREW_NEEDED

    def expert(self) -> Iterator[Waypoint]:
        """Grasp, lift, over the lamp, insert, turn and let go, back up: seven keyposes."""
        bulb = np.asarray(p.getBasePositionAndOrientation(self.bulbs[self.color], physicsClientId=self.world.client)[0])
        grasp = top_down(GRASP_YAW)
        z = bulb[2] + BULB_LENGTH / 2 - GRASP_BELOW_TOP
        low = (f"bulb_{self.color}", f"holder_{self.color}")
        yield Waypoint((bulb[0], bulb[1], z + 0.1), grasp, "open")
        yield Waypoint((bulb[0], bulb[1], z), grasp, "close", "linear", low)
        yield Waypoint((bulb[0], bulb[1], z + LIFT), grasp, "close", "linear", low)
        seated_z = self.socket_floor + SEAT_CLEARANCE + BULB_LENGTH - GRASP_BELOW_TOP
        x, y = self.lamp_xy
        yield Waypoint((x, y, seated_z + 0.08), grasp, "close")
        yield Waypoint((x, y, seated_z), grasp, "close", "linear", ("lamp",))
        turned = top_down(GRASP_YAW - SCREW_TURN)
        yield Waypoint((x, y, seated_z), turned, "open", "linear", ("lamp",))
        yield Waypoint((x, y, seated_z + 0.06), turned, "open", "linear", ("lamp", f"bulb_{self.color}"))

    def objects(self) -> list[ObjectInfo]:
        return [self.object_info(f"bulb_{c}", color=c, rgba=rgba(c), kind="light_bulb") for c in self.colors] + [
            *(self.object_info(f"holder_{c}", color=c, rgba=rgba(c), kind="bulb_holder") for c in self.colors),
            self.object_info("lamp", kind="lamp"),
        ]
