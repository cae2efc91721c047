"""Grill tasks: meat_off_grill (base) and meat_on_grill (novel), chicken or steak."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from .base import ObjectInfo, Task, TaskKind, Waypoint, top_down

MEATS = ("chicken", "steak")
MEAT_HALF = {"chicken": (0.035, 0.024, 0.02), "steak": (0.045, 0.03, 0.012)}
MEAT_RGBA = {"chicken": (0.93, 0.78, 0.52, 1.0), "steak": (0.55, 0.12, 0.1, 1.0)}
GRILL_HALF = (0.09, 0.15, 0.05)
GRILL_RGBA = (0.15, 0.15, 0.15, 1.0)
GRASP_DEPTH = 0.018  # m below the top face at which the fingers close
LIFT = 0.12  # m
PLACE_RADIUS = 0.08  # m: how close to the place spot counts as "next to the grill"


class _GrillTask(Task):
    """A grill and the two meats; the variation names the meat to move."""

    kind = TaskKind.GRASPING
    variation_count = len(MEATS)
    start_on_grill: bool

    def build(self) -> None:
        gx, gy = self.rng.uniform(0.5, 0.58), self.rng.uniform(0.0, 0.12)
        self.grill_xy = np.array([gx, gy])
        self.world.add_box("grill", GRILL_HALF, (gx, gy, GRILL_HALF[2]), GRILL_RGBA, mass=0.0)
        grill_top = 2 * GRILL_HALF[2]
        # One spot per meat on the grill and one beside it (towards -y), at the same x.
        on_grill = {"chicken": np.array([gx, gy + 0.07]), "steak": np.array([gx, gy - 0.07])}
        beside = {"chicken": np.array([gx - 0.06, gy - 0.28]), "steak": np.array([gx + 0.07, gy - 0.28])}
        self.spots = {"grill": on_grill, "table": beside}
        where = "grill" if self.start_on_grill else "table"
        self.meat_yaw = {m: float(self.rng.uniform(-0.3, 0.3)) for m in MEATS}
        for meat in MEATS:
            base_z = grill_top if self.start_on_grill else 0.0
            xy = self.spots[where][meat]
            orn = Rotation.from_euler("z", self.meat_yaw[meat]).as_quat()
            self.world.add_box(meat, MEAT_HALF[meat], (*xy, base_z + MEAT_HALF[meat][2]), MEAT_RGBA[meat],
                               mass=0.05, orientation=orn, friction=1.2)

    @property
    def meat(self) -> str:
        return MEATS[self.variation]

    def meat_pose(self) -> tuple[np.ndarray, float]:
        pos, orn = p.getBasePositionAndOrientation(self.world.body(self.meat), physicsClientId=self.world.client)
        return np.asarray(pos), float(Rotation.from_quat(orn).as_euler("xyz")[2])

    def released(self) -> bool:
        robot, meat = self.world.robot.body_id, self.world.body(self.meat)
        return not p.getContactPoints(bodyA=robot, bodyB=meat, physicsClientId=self.world.client)

    def on_grill(self) -> bool:
        pos, _ = self.meat_pose()
        inside = np.all(np.abs(pos[:2] - self.grill_xy) < np.array(GRILL_HALF[:2]))
        return bool(inside and pos[2] > 2 * GRILL_HALF[2])

    def expert(self) -> Iterator[Waypoint]:
        """Top-down grasp, lift, carry (planned), lower, release: RLBench's five keyposes."""
        pos, yaw = self.meat_pose()
        half = MEAT_HALF[self.meat]
        grasp = top_down(yaw)
        grasp_z = max(pos[2], pos[2] + half[2] - GRASP_DEPTH)
        allowed = (self.meat, "grill", "table")
        yield Waypoint((pos[0], pos[1], pos[2] + LIFT), grasp, "open")
        yield Waypoint((pos[0], pos[1], grasp_z), grasp, "close", "linear", allowed)
        yield Waypoint((pos[0], pos[1], grasp_z + LIFT), grasp, "close", "linear", allowed)
        goal = self.place_spot()
        place_z = self.place_surface_z() + half[2] + (grasp_z - pos[2]) + 0.01
        yield Waypoint((goal[0], goal[1], place_z + LIFT), grasp, "close")
        yield Waypoint((goal[0], goal[1], place_z), grasp, "open", "linear", allowed)

    def place_spot(self) -> np.ndarray:
        return self.spots["table" if self.start_on_grill else "grill"][self.meat]

    def place_surface_z(self) -> float:
        return 0.0 if self.start_on_grill else 2 * GRILL_HALF[2]

    def objects(self) -> list[ObjectInfo]:
        return [self.object_info("grill", color="black", kind="grill")] + [
            self.object_info(m, kind="meat") for m in MEATS
        ]


class MeatOffGrill(_GrillTask):
    name = "meat_off_grill"
    start_on_grill = True

    def instructions(self) -> list[str]:
        m = self.meat
        return [f"take the {m} off the grill", f"pick the {m} up from the grill and put it down on the side",
                f"remove the {m} from the grill and set it down to the side"]

    def success(self) -> bool:
        """The meat rests on the table beside the grill and the gripper has let go."""
        pos, _ = self.meat_pose()
        near = np.linalg.norm(pos[:2] - self.place_spot()) < PLACE_RADIUS
        return bool(near and pos[2] < MEAT_HALF[self.meat][2] + 0.01 and self.released())


class MeatOnGrill(_GrillTask):
    """Novel: both meats start beside the grill; put the named one on it and let go."""

    name = "meat_on_grill"
    start_on_grill = False

    def instructions(self) -> list[str]:
        m = self.meat
        return [f"put the {m} on the grill", f"place the {m} on the grill",
                f"pick up the {m} and put it on the grill"]

    def success(self) -> bool:
        return self.on_grill() and self.released()
