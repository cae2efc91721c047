"""Drawer tasks: open_drawer (base), close_drawer and open_drawer_small (novel).

A cabinet of three drawers on prismatic joints (front = local -x). It stands to the
robot's left with its front towards -y, so that both the robot and the front camera
see the drawer fronts and handles.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from .assets import Articulated, Box, PrismaticLink, articulated_urdf, urdf_file
from .base import ObjectInfo, Task, TaskKind, Waypoint, facing_forward

DRAWERS = ("bottom", "middle", "top")
WOOD = (0.55, 0.38, 0.22, 1.0)
DRAWER_FRONT = (0.85, 0.75, 0.6, 1.0)
HANDLE = (0.25, 0.25, 0.28, 1.0)
HANDLE_STANDOFF = 0.03  # m from the drawer front to the handle bar's axis


@dataclass(frozen=True)
class CabinetSize:
    depth: float = 0.28
    width: float = 0.36
    height: float = 0.40
    wall: float = 0.01
    handle_length: float = 0.10
    travel: float = 0.22  # how far a drawer slides out, m
    plinth: float = 0.06  # m: lifts the bottom handle above the hand's half width


def cabinet(size: CabinetSize) -> Articulated:
    d, w, h, t, z0 = size.depth, size.width, size.height, size.wall, size.plinth
    slot = (h - 2 * t) / 3
    base = [
        Box((d / 2 - t, w / 2 - t, z0 / 2), (0, 0, z0 / 2), WOOD),
        Box((d / 2, w / 2, t / 2), (0, 0, z0 + t / 2), WOOD),
        Box((d / 2, w / 2, t / 2), (0, 0, z0 + h - t / 2), WOOD),
        Box((d / 2, t / 2, h / 2), (0, w / 2 - t / 2, z0 + h / 2), WOOD),
        Box((d / 2, t / 2, h / 2), (0, -(w / 2 - t / 2), z0 + h / 2), WOOD),
        Box((t / 2, w / 2, h / 2), (d / 2 - t / 2, 0, z0 + h / 2), WOOD),
    ] + [Box((d / 2, w / 2 - t, t / 4), (0, 0, z0 + t + k * slot), WOOD) for k in (1, 2)]
    dd, dw, dh = d - 2 * t, w - 2 * t - 0.006, slot - 0.012
    tray = (
        Box((dd / 2, dw / 2, t / 2), (0, 0, t / 2), DRAWER_FRONT),
        Box((t / 2, dw / 2, dh / 2), (-dd / 2 + t / 2 - t, 0, dh / 2), DRAWER_FRONT),
        Box((t / 2, dw / 2, dh / 2 * 0.8), (dd / 2 - t / 2, 0, dh / 2 * 0.8), DRAWER_FRONT),
        Box((dd / 2, t / 2, dh / 2 * 0.8), (0, dw / 2 - t / 2, dh / 2 * 0.8), DRAWER_FRONT),
        Box((dd / 2, t / 2, dh / 2 * 0.8), (0, -(dw / 2 - t / 2), dh / 2 * 0.8), DRAWER_FRONT),
        # The handle: a bar on two posts, its axis HANDLE_STANDOFF in front of the face.
        Box((0.0075, size.handle_length / 2, 0.0075), (-d / 2 - HANDLE_STANDOFF, 0, dh / 2), HANDLE),
        *(
            Box((HANDLE_STANDOFF / 2, 0.006, 0.006), (-d / 2 - HANDLE_STANDOFF / 2, y, dh / 2), HANDLE)
            for y in (-0.4 * size.handle_length, 0.4 * size.handle_length)
        ),
    )
    links = tuple(
        PrismaticLink(
            name=f"drawer_{name}", boxes=tray, origin=(0.0, 0.0, z0 + t + k * slot + 0.004),
            axis=(-1.0, 0.0, 0.0), lower=0.0, upper=size.travel,
        )
        for k, name in enumerate(DRAWERS)
    )
    return Articulated("cabinet", tuple(base), links)


class _DrawerTask(Task):
    """A cabinet placed in front of the robot; the variation picks the drawer."""

    variation_count = len(DRAWERS)
    size = CabinetSize()
    initial_opening = 0.0
    pull_distance = 0.17  # m the expert pulls; success needs success_opening
    success_opening = 0.15  # RLBench's joint condition for open_drawer
    joint_friction = 4.0  # N, so a drawer stays where it is left

    def build(self) -> None:
        self.spec = cabinet(self.size)
        x = self.rng.uniform(0.42, 0.54)
        y = self.rng.uniform(0.34, 0.42)
        self.yaw = np.pi / 2 + self.rng.uniform(-np.pi / 12, np.pi / 12)
        orientation = Rotation.from_euler("z", self.yaw).as_quat()
        self.body = self.world.load_urdf("cabinet", urdf_file(articulated_urdf(self.spec)), (x, y, 0.0), orientation)
        c = self.world.client
        for j in range(len(DRAWERS)):
            p.setJointMotorControl2(self.body, j, p.VELOCITY_CONTROL, force=self.joint_friction, physicsClientId=c)
            p.resetJointState(self.body, j, self.initial_opening if j == self.variation else 0.0, physicsClientId=c)

    @property
    def drawer(self) -> str:
        return DRAWERS[self.variation]

    def opening(self) -> float:
        """How far the target drawer is out, m."""
        return p.getJointState(self.body, self.variation, physicsClientId=self.world.client)[0]

    def handle_position(self, drawer: int | None = None) -> np.ndarray:
        """Centre of a drawer's handle bar (the target drawer's by default) in the base frame, now."""
        j = self.variation if drawer is None else drawer
        link_pos, link_orn = p.getLinkState(self.body, j, physicsClientId=self.world.client)[4:6]
        handle = self.spec.links[j].boxes[5].center
        return np.asarray(p.multiplyTransforms(link_pos, link_orn, handle, (0, 0, 0, 1))[0])

    def outward(self) -> np.ndarray:
        """Unit vector out of the cabinet front, base frame."""
        return Rotation.from_euler("z", self.yaw).apply([-1.0, 0.0, 0.0])

    def objects(self) -> list[ObjectInfo]:
        # Every drawer and every handle, whichever the variation names: the manual detector's
        # context is the whole scene, as the som detector's is.
        half = np.array([0.0075, self.size.handle_length / 2, 0.0075])
        handles = [ObjectInfo(name=f"cabinet/drawer_{name}/handle", position=tuple(self.handle_position(j).tolist()),
                              extent=tuple((2 * half).tolist()), attributes={"placement": name, "kind": "handle"})
                   for j, name in enumerate(DRAWERS)]
        return [
            self.object_info("cabinet", kind="cabinet"),
            *(self.object_info("cabinet", link=j, placement=name) for j, name in enumerate(DRAWERS)),
            *handles,
        ]


class OpenDrawer(_DrawerTask):
    name = "open_drawer"
    kind = TaskKind.GRASPING

    def instructions(self) -> list[str]:
        d = self.drawer
        return [f"open the {d} drawer", f"grip the {d} handle and pull the {d} drawer open",
                f"slide the {d} drawer open"]

    def success(self) -> bool:
        return self.opening() > self.success_opening

    def expert(self) -> Iterator[Waypoint]:
        handle, out = self.handle_position(), self.outward()
        grasp = facing_forward(self.yaw)
        link = f"cabinet/drawer_{self.drawer}"
        yield Waypoint(tuple(handle + 0.10 * out), grasp, "open")
        yield Waypoint(tuple(handle), grasp, "close", "linear", (link,))
        yield Waypoint(tuple(handle + self.pull_distance * out), grasp, "open", "linear", ("cabinet", link))


class OpenDrawerSmall(OpenDrawer):
    """Novel: the same task on a smaller cabinet with smaller drawers and handles."""

    name = "open_drawer_small"
    size = CabinetSize(depth=0.24, width=0.26, height=0.30, handle_length=0.07, travel=0.18, plinth=0.08)
    pull_distance = 0.15
    success_opening = 0.12


class CloseDrawer(_DrawerTask):
    """Novel: the target drawer starts open; push it shut (touch, no grasp)."""

    name = "close_drawer"
    kind = TaskKind.TOUCH
    initial_opening = 0.2

    def instructions(self) -> list[str]:
        d = self.drawer
        return [f"close the {d} drawer", f"shut the {d} drawer", f"slide the {d} drawer shut"]

    def success(self) -> bool:
        return self.opening() < 0.03

    def expert(self) -> Iterator[Waypoint]:
        handle, out = self.handle_position(), self.outward()
        push = facing_forward(self.yaw)
        link = f"cabinet/drawer_{self.drawer}"
        # The closed fingertips touch the bar ~1.5 cm beyond the grasp target.
        shut = handle - (self.initial_opening - 0.01) * out + 0.015 * out
        yield Waypoint(tuple(handle + 0.08 * out), push, "close")
        yield Waypoint(tuple(shut), push, "close", "linear", ("cabinet", link))
