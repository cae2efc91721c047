"""put_item_in_drawer (base): open the named drawer of the drawer tasks' cabinet, then take
the item from the cabinet's top (as in RLBench) and put it into the drawer."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from .assets import add_cube, grasped
from .base import ObjectInfo, TaskKind, Waypoint, facing_forward, top_down
from .drawers import _DrawerTask

ITEM_HALF = 0.02  # m: a 4 cm cube
ITEM_RGBA = (0.9, 0.45, 0.1, 1.0)
GRASP_ABOVE_CENTER = 0.005  # m
DROP = 0.02  # m above the drawer floor at which the item is let go (tilted, its lowest edge is 8 mm lower)
LIFT = 0.1  # m: higher above the cabinet's top leaves the reach
MAX_REACH = 0.56  # m from the robot's base axis to the item on the cabinet
PULL = 0.21  # m the drawer is pulled out (of its 0.22 m travel): room for the hand
# How the hand holds the item over the drawer: tilted out of the cabinet and shifted along the
# drawer's width (away from the robot; the palm stays between the tray's walls). Measured over
# 12 bottom-drawer scenes: 2-12 arm poses reach the drop point upright-ish (0.45 rad, no
# shift), 8-20 with these.
PLACE_TILT = 0.6  # rad
PLACE_SHIFT = 0.04  # m


class PutItemInDrawer(_DrawerTask):
    name = "put_item_in_drawer"
    kind = TaskKind.GRASPING

    def build(self) -> None:
        super().build()
        # On the top's front half, within a top-down grasp's reach at 0.46 m up.
        cabinet = np.asarray(p.getBasePositionAndOrientation(self.body, physicsClientId=self.world.client)[0])
        across = np.array([-self.outward()[1], self.outward()[0], 0.0])
        spots = [(cabinet + self.outward() * self.rng.uniform(0.03, 0.07) + across * self.rng.uniform(-0.06, 0.06))[:2]
                 for _ in range(8)]
        reachable = [xy for xy in spots if np.linalg.norm(xy) < MAX_REACH]
        xy = reachable[0] if reachable else min(spots, key=lambda q: float(np.linalg.norm(q)))
        top = self.size.plinth + self.size.height
        yaw = float(self.rng.uniform(-np.pi / 4, np.pi / 4))
        self.item = add_cube(self.world, "item", ITEM_HALF, (*xy, top + ITEM_HALF), ITEM_RGBA, yaw)

    def instructions(self) -> list[str]:
        d = self.drawer
        return [f"put the item in the {d} drawer", f"put the block away in the {d} drawer",
                f"open the {d} drawer and place the block inside of it", f"leave the block in the {d} drawer"]

    def _in_drawer_frame(self) -> np.ndarray:
        """The item's centre in the target drawer's link frame (m)."""
        c = self.world.client
        link_pos, link_orn = p.getLinkState(self.body, self.variation, physicsClientId=c)[4:6]
        item = p.getBasePositionAndOrientation(self.item, physicsClientId=c)[0]
        inv_pos, inv_orn = p.invertTransform(link_pos, link_orn)
        return np.asarray(p.multiplyTransforms(inv_pos, inv_orn, item, (0, 0, 0, 1))[0])

    def success(self) -> bool:
        """The item lies inside the target drawer's tray and the gripper does not hold it."""
        floor, _, _, side, *_ = self.spec.links[self.variation].boxes
        inner_x = floor.half_extents[0]
        inner_y = floor.half_extents[1] - 2 * side.half_extents[1]
        x, y, z = self._in_drawer_frame()
        inside = abs(x) < inner_x and abs(y) < inner_y and 0.0 < z < 2 * side.half_extents[2]
        return bool(inside and not grasped(self.world, self.item))

    def drop_point(self) -> np.ndarray:
        """Where the item's centre goes (m, base frame): mid-way along the drawer's part that
        is out of the cabinet, ITEM_HALF + DROP above its floor."""
        c = self.world.client
        link_pos, link_orn = p.getLinkState(self.body, self.variation, physicsClientId=c)[4:6]
        floor, front, *_ = self.spec.links[self.variation].boxes
        out = self.outward()
        cabinet_front = np.asarray(p.getBasePositionAndOrientation(self.body, physicsClientId=c)[0]) \
            + out * self.size.depth / 2
        tray_front = np.asarray(link_pos) + out * (-front.center[0] - front.half_extents[0])
        spot = (cabinet_front + tray_front) / 2
        spot[2] = link_pos[2] + 2 * floor.half_extents[2] + ITEM_HALF + DROP
        return spot

    def expert(self) -> Iterator[Waypoint]:
        handle, out = self.handle_position(), self.outward()
        grasp = facing_forward(self.yaw)
        link = f"cabinet/drawer_{self.drawer}"
        yield Waypoint(tuple(handle + 0.10 * out), grasp, "open")
        yield Waypoint(tuple(handle), grasp, "close", "linear", (link,))
        pulled = handle + PULL * out
        yield Waypoint(tuple(pulled), grasp, "open", "linear", ("cabinet", link))
        yield Waypoint(tuple(pulled + 0.08 * out), grasp, "open", "linear", ("cabinet", link))
        item, orn = p.getBasePositionAndOrientation(self.item, physicsClientId=self.world.client)
        item_yaw = float(Rotation.from_quat(orn).as_euler("xyz")[2])
        # The palm's long side along the drawer's width, so that it fits between the tray's
        # walls; tilted out of the cabinet so that the forearm and wrist pass in front of the
        # closed drawers' handles (upright, no arm pose reaches the bottom drawer).
        width = np.array([-np.sin(self.yaw), np.cos(self.yaw), 0.0])
        place = tuple((Rotation.from_rotvec(-PLACE_TILT * width) * Rotation.from_quat(top_down(self.yaw))).as_quat())
        # Of the item's two face-aligned grasps, the one nearer the placing yaw (mod 180 deg).
        pick_yaw = min((item_yaw, item_yaw + np.pi / 2),
                       key=lambda a: abs((a - self.yaw + np.pi / 2) % np.pi - np.pi / 2))
        pick = top_down(pick_yaw)
        z = item[2] + GRASP_ABOVE_CENTER
        yield Waypoint((item[0], item[1], z + LIFT), pick, "open")
        yield Waypoint((item[0], item[1], z), pick, "close", "linear", ("item", "cabinet"))
        yield Waypoint((item[0], item[1], z + LIFT), pick, "close", "linear", ("item", "cabinet"))
        spot = self.drop_point() - PLACE_SHIFT * width + np.array([0.0, 0.0, GRASP_ABOVE_CENTER])
        yield Waypoint(tuple(spot + [0.0, 0.0, LIFT]), place, "close")
        # Planned, not a straight line: the arm pose that reaches down past the handles is not
        # always the one that continues from above.
        yield Waypoint(tuple(spot), place, "open", "plan")

    def objects(self) -> list[ObjectInfo]:
        return super().objects() + [self.object_info("item", kind="item")]
