"""pour_from_cup_to_cup (additional novel): pour the liquid from one cup into another.

The liquid is 25 small spheres in the source cup (the cups of cups.py). Success is physical:
enough of them have to end up inside the target cup. The expert grips the source cup, holds
it above and just behind the target and tips it about the finger axis, so that the cup's
mouth turns away from the fingers and over the target.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from .assets import COLOR_NAMES, scatter
from .base import ObjectInfo, Waypoint, top_down
from .cups import CUP_BOTTOM_APOTHEM, CUP_HEIGHT, CUP_WALL, TAPER, _CupsTask

PARTICLE_RADIUS = 0.0055  # m
PARTICLE_MASS = 0.002  # kg
PARTICLE_RGBA = (0.35, 0.6, 0.95, 1.0)
LAYERS, PER_LAYER = 5, 5  # 25 particles: a cup a third full
POURED_SHARE = 0.6  # of the particles in the target cup that counts as poured
TILT = 1.9  # rad the expert tips the cup (110 deg)
# The source's grasp point (the pivot) relative to the target cup: upright, the source's
# bottom is 6 cm above the target's rim; tipped, its lip is over the target's mouth and the
# hand, which tips with the cup, lies beyond the target with the wrist above the table.
PRE_POUR_HEIGHT = 0.11  # m above the target's rim
POUR_HEIGHT = 0.08  # m above the target's rim
POUR_OFFSET = 0.035  # m back from the target's axis


class PourFromCupToCup(_CupsTask):
    """Variation v: pour from the cup of colour v into a cup of a sampled colour."""

    name = "pour_from_cup_to_cup"
    variation_count = len(COLOR_NAMES)

    @property
    def source(self) -> str:
        return COLOR_NAMES[self.variation]

    def build(self) -> None:
        self.target = str(self.rng.choice([c for c in COLOR_NAMES if c != self.source]))
        # The target within the reach of a forward pour (the hand ends 0.2 m beyond it).
        target = scatter(self.rng, 1, 0.0, x=(0.36, 0.48), y=(-0.15, 0.15))[0]
        source = scatter(self.rng, 1, 0.0, avoid=[target], avoid_gap=0.18)[0]
        self.add_cups([self.source, self.target], [source, target])
        self.particles = self._fill(self.source)

    def _fill(self, color: str) -> list[int]:
        """Spheres in layers inside a cup. They are not registered with the world: liquid is no
        obstacle for the planner (it moves with the cup it is in)."""
        c = self.world.client
        bottom, _ = self.cup_pose(color)
        shape = p.createCollisionShape(p.GEOM_SPHERE, radius=PARTICLE_RADIUS, physicsClientId=c)
        visual = p.createVisualShape(p.GEOM_SPHERE, radius=PARTICLE_RADIUS, rgbaColor=PARTICLE_RGBA, physicsClientId=c)
        out = []
        for layer in range(LAYERS):
            z = bottom[2] + 0.008 + PARTICLE_RADIUS + layer * 2.2 * PARTICLE_RADIUS
            inner = CUP_BOTTOM_APOTHEM + TAPER * (z - bottom[2]) - CUP_WALL / 2 - PARTICLE_RADIUS
            turn = layer * np.pi / PER_LAYER  # staggered layers settle into a denser pile
            for k in range(PER_LAYER):
                a = turn + 2 * np.pi * k / PER_LAYER
                xy = bottom[:2] + 0.75 * inner * np.array([np.cos(a), np.sin(a)])
                body = p.createMultiBody(PARTICLE_MASS, shape, visual, [*xy, z], physicsClientId=c)
                p.changeDynamics(body, -1, lateralFriction=0.3, physicsClientId=c)
                out.append(body)
        return out

    def instructions(self) -> list[str]:
        s, t = self.source, self.target
        return [f"pour liquid from the {s} cup to the {t} cup", f"pour the contents of the {s} cup into the {t} cup",
                f"empty the {s} cup into the {t} cup"]

    def in_cup(self, color: str) -> int:
        """How many particles are inside a cup (within its walls, below its rim)."""
        bottom, _ = self.cup_pose(color)
        count = 0
        for body in self.particles:
            q = np.asarray(p.getBasePositionAndOrientation(body, physicsClientId=self.world.client)[0])
            h = q[2] - bottom[2]
            inside = np.linalg.norm(q[:2] - bottom[:2]) < CUP_BOTTOM_APOTHEM + TAPER * max(h, 0.0)
            count += bool(inside and 0.0 < h < CUP_HEIGHT)
        return count

    def success(self) -> bool:
        return self.in_cup(self.target) >= POURED_SHARE * len(self.particles)

    def expert(self) -> Iterator[Waypoint]:
        """Grasp, lift, hold above and behind the target, tip, set upright: six keyposes.

        The pour goes forwards (+x): tipped, the hand points away from the robot, which
        reaches it everywhere in the target's area (measured); pouring sideways or back
        towards the robot brings the wrist down to the table.
        """
        yield from self.pick(self.source)
        target, _ = self.cup_pose(self.target)
        # Hand x along the pour: tipping about the finger axis (hand y) swings the mouth that
        # way, clear of the fingers.
        d = np.array([1.0, 0.0])
        upright = Rotation.from_quat(top_down(0.0))  # hand x = +x
        finger_axis = upright.apply([0.0, 1.0, 0.0])
        tipped = Rotation.from_rotvec(TILT * finger_axis) * upright
        if tipped.apply([0.0, 0.0, -1.0])[:2] @ d < 0:  # the cup's up must turn towards the target
            tipped = Rotation.from_rotvec(-TILT * finger_axis) * upright
        xy, rim = target[:2] - POUR_OFFSET * d, target[2] + CUP_HEIGHT
        yield Waypoint((*xy, rim + PRE_POUR_HEIGHT), tuple(upright.as_quat()), "close")
        yield Waypoint((*xy, rim + POUR_HEIGHT), tuple(tipped.as_quat()), "close", "linear")
        yield Waypoint((*xy, rim + PRE_POUR_HEIGHT), tuple(upright.as_quat()), "close", "linear")

    def objects(self) -> list[ObjectInfo]:
        centers = np.array([p.getBasePositionAndOrientation(b, physicsClientId=self.world.client)[0]
                            for b in self.particles])
        lo, hi = centers.min(axis=0) - PARTICLE_RADIUS, centers.max(axis=0) + PARTICLE_RADIUS
        liquid = ObjectInfo("liquid", tuple(((lo + hi) / 2).tolist()), tuple((hi - lo).tolist()),
                            attributes={"kind": "liquid", "particles": str(len(self.particles))})
        return super().objects() + [liquid]
