"""Objects built from primitives: colours, articulated and rigid bodies as generated URDF,
scene layout and the screw monitor shared by the tasks.

A URDF string written to a cache file keeps joint limits and dynamics, which
`createMultiBody` does not report back (see the notes).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from gravmad_core.fileio import cached_text_file
from gravmad_core.foundation.vocabulary import COLORS
from gravmad_core.motion.panda import FINGER_JOINTS as PANDA_FINGER_LINKS  # a finger's link = its joint

from ..world.world import World
from .base import LayoutError

# The RLBench colour set of the core's vocabulary (name -> rgb), used for colour variations.
COLOR_NAMES: tuple[str, ...] = tuple(COLORS)


def rgba(color: str, alpha: float = 1.0) -> tuple[float, float, float, float]:
    return (*COLORS[color], alpha)


@dataclass(frozen=True)
class Box:
    """A box of a link: half extents, centre and roll-pitch-yaw (rad) in the link frame (metres)."""

    half_extents: tuple[float, float, float]
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.8, 0.8, 0.8, 1.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Cylinder:
    """A cylinder of a link, its axis along the part's z: radius, length, centre, rpy (m, rad)."""

    radius: float
    length: float
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.8, 0.8, 0.8, 1.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


Part = Box | Cylinder


@dataclass(frozen=True)
class PrismaticLink:
    """A child link of the base on a prismatic joint (drawer, button cap)."""

    name: str
    boxes: tuple[Part, ...]
    origin: tuple[float, float, float]  # joint origin in the base frame of the body
    axis: tuple[float, float, float]
    lower: float
    upper: float
    mass: float = 0.2
    damping: float = 1.0
    friction: float = 0.5


@dataclass(frozen=True)
class Articulated:
    """A body of boxes and cylinders: a base link and prismatic child links.

    base_inertia: the base's principal moments (kg m^2) about its origin; None keeps the
    small default (right for fixed bases, too large for light free bodies such as cups).
    """

    name: str
    base_parts: tuple[Part, ...]
    links: tuple[PrismaticLink, ...] = field(default_factory=tuple)
    base_mass: float = 0.0
    base_inertia: tuple[float, float, float] | None = None


def _vec(v: tuple[float, ...]) -> str:
    return " ".join(f"{x:.6f}" for x in v)


def _geometry(parts: tuple[Part, ...]) -> str:
    out = []
    for i, part in enumerate(parts):
        if isinstance(part, Box):
            shape = f'<box size="{_vec(tuple(2 * h for h in part.half_extents))}"/>'
        else:
            shape = f'<cylinder radius="{part.radius:.6f}" length="{part.length:.6f}"/>'
        origin = f'<origin xyz="{_vec(part.center)}" rpy="{_vec(part.rpy)}"/>'
        out.append(
            f'<visual>{origin}<geometry>{shape}</geometry>'
            f'<material name="m{i}"><color rgba="{_vec(part.rgba)}"/></material></visual>'
            f'<collision>{origin}<geometry>{shape}</geometry></collision>'
        )
    return "".join(out)


def _inertial(mass: float, moments: tuple[float, float, float] | None = None) -> str:
    ixx, iyy, izz = moments if moments is not None else (0.001, 0.001, 0.001)
    return (f'<inertial><mass value="{mass}"/><origin xyz="0 0 0"/>'
            f'<inertia ixx="{ixx:.8f}" iyy="{iyy:.8f}" izz="{izz:.8f}" ixy="0" ixz="0" iyz="0"/></inertial>')


def articulated_urdf(spec: Articulated) -> str:
    """The URDF text of an articulated body made of boxes and cylinders."""
    out = [f'<?xml version="1.0"?><robot name="{spec.name}">',
           f'<link name="base">{_inertial(spec.base_mass, spec.base_inertia)}{_geometry(spec.base_parts)}</link>']
    for link in spec.links:
        out.append(f'<link name="{link.name}">{_inertial(link.mass)}{_geometry(link.boxes)}</link>')
        out.append(
            f'<joint name="{link.name}_joint" type="prismatic"><parent link="base"/>'
            f'<child link="{link.name}"/><origin xyz="{_vec(link.origin)}" rpy="0 0 0"/>'
            f'<axis xyz="{_vec(link.axis)}"/>'
            f'<limit lower="{link.lower}" upper="{link.upper}" effort="100" velocity="1"/>'
            f'<dynamics damping="{link.damping}" friction="{link.friction}"/></joint>'
        )
    out.append("</robot>")
    return "".join(out)


def urdf_file(text: str) -> str:
    """Path of a cache file holding the URDF text."""
    return cached_text_file(text, "gravmad_asset_", ".urdf")


def _part_corners(part: Part) -> np.ndarray:
    """(8, 3) corners of a part's bounding box in the link frame, m."""
    half = np.array(part.half_extents if isinstance(part, Box) else (part.radius, part.radius, part.length / 2))
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return Rotation.from_euler("xyz", part.rpy).apply(signs * half) + np.asarray(part.center)


def box_inertia(parts: Sequence[Part], mass: float) -> tuple[float, float, float]:
    """Principal moments (kg m^2) about the origin of a solid box of `mass` spanning the parts."""
    corners = np.concatenate([_part_corners(q) for q in parts])
    reach = np.max(np.abs(corners), axis=0)  # about the origin, not the parts' centre
    x2, y2, z2 = (2 * reach) ** 2
    return (mass / 12 * (y2 + z2), mass / 12 * (x2 + z2), mass / 12 * (x2 + y2))


def add_rigid(world: World, name: str, parts: Sequence[Part], position: Sequence[float],
              yaw: float = 0.0, mass: float = 0.0, friction: float = 1.0) -> int:
    """A one-link body of several primitives (a cup, a rack), as generated URDF.

    mass 0 makes it fixed. Its origin (= its centre of mass, the pose PyBullet reports) is
    the parts' frame origin, placed at `position` (base frame, m) turned by `yaw` (rad).
    """
    parts = tuple(parts)
    inertia = box_inertia(parts, mass) if mass > 0 else None
    spec = Articulated(name, parts, base_mass=mass, base_inertia=inertia)
    orientation = Rotation.from_euler("z", yaw).as_quat()
    # Without the flag PyBullet turns URDF cylinders into meshes, which the planner cannot take.
    body = p.loadURDF(urdf_file(articulated_urdf(spec)), list(position), orientation.tolist(), useFixedBase=mass == 0,
                      flags=p.URDF_USE_IMPLICIT_CYLINDER, physicsClientId=world.client)
    world.register(name, body)
    p.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=world.client)
    return body


def add_cube(world: World, name: str, half: float, position: Sequence[float], color: tuple[float, float, float, float],
             yaw: float = 0.0, mass: float = 0.05) -> int:
    """A cube for the gripper to pick up (a block, the drawer item), `half` m half a side."""
    orientation = Rotation.from_euler("z", yaw).as_quat()
    body = world.add_box(name, (half,) * 3, position, color, mass=mass, orientation=orientation)
    # Friction anchors: without them the fingers now and then stuck on a cube as they opened,
    # held there by contacts whose normals had flipped (2 of 20 put_item_in_drawer demos of
    # the middle drawer failed so; none of the same 20 with anchors). They do not cure it:
    # stack_blocks, seeds 0 and 1 of its 60 variations, had 1 such failure in 120 demos with
    # them (v32 seed 0) and 1 without (v48 seed 1), both after a loosened grip (fingers 1 mm
    # wider on arrival than when lifted).
    p.changeDynamics(body, -1, frictionAnchor=1, physicsClientId=world.client)
    return body


def add_cylinder(world: World, name: str, radius: float, length: float, position: Sequence[float],
                 color: tuple[float, float, float, float], mass: float = 0.0, friction: float = 1.0) -> int:
    """An upright cylinder body (one primitive, so that the expert can hold it); mass 0 = static."""
    c = world.client
    col = p.createCollisionShape(p.GEOM_CYLINDER, radius=radius, height=length, physicsClientId=c)
    vis = p.createVisualShape(p.GEOM_CYLINDER, radius=radius, length=length, rgbaColor=list(color), physicsClientId=c)
    body = p.createMultiBody(mass, col, vis, list(position), physicsClientId=c)
    p.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=c)
    return world.register(name, body)


# m: where objects grasped among others lie; nearer the robot, straight descents onto them
# met IK jumps (a few percent of the demos at x < 0.375 m).
NEAR_GRASP_X = (0.38, 0.58)


SCATTER_RESTARTS = 100  # fresh layouts tried before the constraints count as unsatisfiable


def scatter(rng: np.random.Generator, n: int, min_gap: float, x: tuple[float, float] = (0.34, 0.58),
            y: tuple[float, float] = (-0.22, 0.22), avoid: Sequence[np.ndarray] = (),
            avoid_gap: float | None = None) -> list[np.ndarray]:
    """n table positions (m, base frame) at least min_gap apart and avoid_gap (default
    min_gap) from the positions in `avoid`, seeded.

    Placed one at a time (resampling a placement that does not fit, 200 n tries), starting
    again when the table is too crowded for the next one; LayoutError, naming the
    constraints, after SCATTER_RESTARTS such starts (Task adds the task, variation and seed).
    """
    avoid_gap = min_gap if avoid_gap is None else avoid_gap
    if n <= 0:
        return []
    for _ in range(SCATTER_RESTARTS):
        placed: list[np.ndarray] = []
        for _ in range(200 * n):
            xy = np.array([rng.uniform(*x), rng.uniform(*y)])
            if (all(np.linalg.norm(xy - q) >= avoid_gap for q in avoid)
                    and all(np.linalg.norm(xy - q) >= min_gap for q in placed)):
                placed.append(xy)
                if len(placed) == n:
                    return placed
    raise LayoutError(
        f"cannot place {n} objects {min_gap} m apart in x {x} m, y {y} m, {avoid_gap} m clear of "
        f"{len(avoid)} other positions ({SCATTER_RESTARTS} layouts of {200 * n} tries)"
    )


def top_down_near(yaw: float, xy: Sequence[float]) -> tuple[float, float, float, float]:
    """top_down(yaw) for a grasp at xy (m, base frame), the yaw taken mod 180 deg (the fingers
    are alike) so that the last wrist joint sits mid-range.

    That joint turns by about 1.2 x the object's azimuth less the yaw (measured with the
    planner's IK); top_down's fixed yaw range puts it at its limit for objects off to the
    side, where straight moves then fail with joint jumps.
    """
    middle = np.pi / 4 + 1.2 * np.arctan2(xy[1], xy[0])
    yaw = middle + (yaw - middle + np.pi / 2) % np.pi - np.pi / 2
    return tuple(Rotation.from_euler("xz", [np.pi, yaw]).as_quat())


# The open hand pointing down, measured (AABB) in the grasp target's frame: the fingers reach
# 7 cm out along the finger axis and 1.5 cm across it, down to 1.1 cm below the grasp target;
# the palm 10.5 cm and 3.6 cm, from 3.5 cm above it.
FINGER_REACH, FINGER_HALF_WIDTH = 0.07, 0.015
PALM_REACH, PALM_HALF_WIDTH, PALM_ABOVE = 0.105, 0.036, 0.035


def hand_clearance(yaw: float, center: np.ndarray, grasp_z: float,
                   others: Sequence[tuple[np.ndarray, float, float]]) -> float:
    """Smallest gap (m, negative = overlap) in the table plane between the open hand of a
    top_down(yaw) grasp at `center` (xy, m) and other objects, each (xy, radius, top z): the
    fingers count for every object, the palm for those reaching above its bottom."""
    along = np.array([-np.sin(yaw), np.cos(yaw)])  # top_down's finger axis
    across = np.array([along[1], -along[0]])
    gaps = [1.0]
    for xy, radius, top in others:
        d = np.asarray(xy) - center
        gaps.append(max(abs(d @ along) - FINGER_REACH, abs(d @ across) - FINGER_HALF_WIDTH) - radius)
        if top > grasp_z + PALM_ABOVE:
            gaps.append(max(abs(d @ along) - PALM_REACH, abs(d @ across) - PALM_HALF_WIDTH) - radius)
    return min(gaps)


def _fingers_touching(world: World, body: int) -> list[bool]:
    robot, c = world.robot.body_id, world.client
    return [bool(p.getContactPoints(bodyA=robot, bodyB=body, linkIndexA=finger, physicsClientId=c))
            for finger in PANDA_FINGER_LINKS]


def grasped(world: World, body: int) -> bool:
    """Whether both fingers touch `body` (RLBench's "grasped"; one finger brushing it as the
    gripper opens is not a grasp)."""
    return all(_fingers_touching(world, body))


def touched(world: World, body: int) -> bool:
    """Whether a finger touches `body`."""
    return any(_fingers_touching(world, body))


class ScrewMonitor:
    """Measures screwing: how far a body (lid, bulb) has turned while it sits in its seat.

    Seated: the body's origin within `radius` (m) of the seat axis at `seat_xy`, within
    `height_tolerance` (m) of `seated_z`, tilted less than 0.2 rad. `turned` (rad) adds up
    the clockwise rotation seen from above (tightening a right-hand thread) while seated and
    starts again from 0 whenever the body leaves the seat. Updated every control period.
    """

    MAX_TILT = 0.2  # rad

    def __init__(self, world: World, body: int, seat_xy: Sequence[float], seated_z: float,
                 radius: float, height_tolerance: float) -> None:
        self.world, self.body = world, body
        self.seat_xy, self.seated_z = np.asarray(seat_xy, float), seated_z
        self.radius, self.height_tolerance = radius, height_tolerance
        self.turned = 0.0
        self._yaw: float | None = None
        world.on_tick(self.update)

    def _pose(self) -> tuple[np.ndarray, Rotation]:
        pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self.world.client)
        return np.asarray(pos), Rotation.from_quat(orn)

    def seated(self) -> bool:
        pos, rot = self._pose()
        tilt = np.arccos(np.clip(rot.apply([0.0, 0.0, 1.0])[2], -1.0, 1.0))
        return bool(np.linalg.norm(pos[:2] - self.seat_xy) < self.radius
                    and abs(pos[2] - self.seated_z) < self.height_tolerance and tilt < self.MAX_TILT)

    def update(self) -> None:
        if not self.seated():
            self.turned, self._yaw = 0.0, None
            return
        m = self._pose()[1].as_matrix()
        yaw = float(np.arctan2(m[1, 0], m[0, 0]))
        if self._yaw is not None:
            # Wrapped step: a control period turns far less than half a turn.
            self.turned -= (yaw - self._yaw + np.pi) % (2 * np.pi) - np.pi
        self._yaw = yaw
