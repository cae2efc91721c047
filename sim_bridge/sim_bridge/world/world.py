"""The PyBullet world: a table, the Panda at the base origin, cameras, named bodies.

Units and frames: metres, radians, seconds; world = robot base frame (x forward, y left,
z up, REP-103); the table top is z = 0.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

import numpy as np
import pybullet as p

from gravmad_core.motion import panda
from gravmad_core.motion.collision import Obstacle
from gravmad_core.motion.trajectory import JointTrajectory

from .cameras import Camera, CameraFrame, CameraSpec, default_camera_specs
from .panda_sim import PandaSim

PHYSICS_DT = 1.0 / 240.0
CONTROL_DT = 0.05  # 20 Hz, the recording and command rate (RLBench's step)
SUBSTEPS = round(CONTROL_DT / PHYSICS_DT)
TABLE_HALF_EXTENTS = (0.75, 0.8, 0.025)
TABLE_CENTER = (0.45, 0.0, -0.025)
TABLE_COLOR = (0.72, 0.58, 0.42, 1.0)

_SHAPES = {p.GEOM_BOX: "box", p.GEOM_CYLINDER: "cylinder", p.GEOM_SPHERE: "sphere"}


class World:
    """One simulation client with the table scene and the robot; tasks add bodies to it."""

    def __init__(self, cameras: Sequence[str] = ("front",), image_size: int = 256) -> None:
        specs = default_camera_specs(image_size)
        unknown = [c for c in cameras if c not in specs]
        if unknown:
            raise ValueError(f"unknown camera(s) {unknown}; known: {sorted(specs)}")
        self.camera_specs: dict[str, CameraSpec] = {c: specs[c] for c in cameras}
        self.client = p.connect(p.DIRECT)
        self._tick_callbacks: list[Callable[[], None]] = []
        # Arm trajectories refused for the Panda's joint or velocity limits since the world was
        # made (a task reset keeps the count: it measures a whole run).
        self.limit_refusals = 0
        self.reset()

    def reset(self) -> None:
        """Empty the world: table and robot only, the same state every time."""
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.setTimeStep(PHYSICS_DT, physicsClientId=c)
        p.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=c)
        self.names: dict[int, str] = {}
        self._tick_callbacks.clear()
        self.time = 0.0
        self.add_box("table", TABLE_HALF_EXTENTS, TABLE_CENTER, TABLE_COLOR, mass=0.0)
        self.robot = PandaSim(c)
        self.cameras = {n: Camera(s, c, self.robot.body_id) for n, s in self.camera_specs.items()}

    # -- building -----------------------------------------------------------------------
    def add_box(
        self, name: str, half_extents: Iterable[float], position: Iterable[float],
        rgba: Iterable[float], mass: float = 0.1, orientation: Iterable[float] = (0, 0, 0, 1),
        friction: float = 1.0, collide: bool = True,
    ) -> int:
        """A box body; mass 0 makes it static; collide=False makes it a marking (visual only)."""
        c = self.client
        he = list(half_extents)
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=he, physicsClientId=c) if collide else -1
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=he, rgbaColor=list(rgba), physicsClientId=c)
        body = p.createMultiBody(mass, col, vis, list(position), list(orientation), physicsClientId=c)
        p.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=c)
        return self.register(name, body)

    def load_urdf(self, name: str, path: str, position: Iterable[float],
                  orientation: Iterable[float] = (0, 0, 0, 1), fixed: bool = True) -> int:
        body = p.loadURDF(path, list(position), list(orientation), useFixedBase=fixed,
                          physicsClientId=self.client)
        return self.register(name, body)

    def register(self, name: str, body: int) -> int:
        if name in self.names.values():
            raise ValueError(f"a body named {name!r} exists already")
        self.names[body] = name
        return body

    def body(self, name: str) -> int:
        for body, n in self.names.items():
            if n == name:
                return body
        raise KeyError(f"no body named {name!r}; bodies: {sorted(self.names.values())}")

    def on_tick(self, callback: Callable[[], None]) -> None:
        """Call `callback` after every control period (task monitors: presses, lights)."""
        self._tick_callbacks.append(callback)

    # -- running --------------------------------------------------------------------------
    def tick(self, arm_targets: Callable[[float], np.ndarray] | None = None) -> None:
        """Advance one control period; `arm_targets(t)` gives the arm target at sim time t."""
        for _ in range(SUBSTEPS):
            if arm_targets is not None:
                self.robot.command_arm(arm_targets(self.time + PHYSICS_DT))
            p.stepSimulation(physicsClientId=self.client)
            self.time += PHYSICS_DT
        for callback in self._tick_callbacks:
            callback()

    def check_arm_command(self, trajectory: JointTrajectory) -> None:
        """panda.LimitViolation, counted in limit_refusals, for a trajectory a real Panda refuses
        (outside its joint or velocity limits); such a trajectory must not be executed."""
        try:
            panda.check_limits(trajectory.times, trajectory.positions)
        except panda.LimitViolation:
            self.limit_refusals += 1
            raise

    def follow(self, trajectory: JointTrajectory, on_tick: Callable[[], None] | None = None,
               settle_ticks: int = 1) -> None:
        """Track a joint trajectory like a ros2_control trajectory controller, then hold.
        panda.LimitViolation (nothing moves) for one outside the Panda's limits."""
        self.check_arm_command(trajectory)
        start = self.time
        n = int(np.ceil(trajectory.duration / CONTROL_DT)) + settle_ticks
        for _ in range(n):
            self.tick(lambda t: trajectory.sample(t - start))
            if on_tick is not None:
                on_tick()

    def render(self, names: Iterable[str] | None = None) -> dict[str, CameraFrame]:
        return {n: self.cameras[n].render() for n in (names or self.cameras)}

    # -- ground truth ---------------------------------------------------------------------
    def link_name(self, body: int, link: int) -> str:
        """'name' for a base link, 'name/link' for the links of an articulated body."""
        if link < 0:
            return self.names[body]
        info = p.getJointInfo(body, link, physicsClientId=self.client)
        return f"{self.names[body]}/{info[12].decode()}"

    def aabb(self, body: int, link: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds of a body (all links) or one link, base frame."""
        c = self.client
        links = [link] if link is not None else [-1] + list(range(p.getNumJoints(body, physicsClientId=c)))
        boxes = np.array([p.getAABB(body, lk, physicsClientId=c) for lk in links])
        return boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)

    def obstacles(self) -> list[Obstacle]:
        """Every collision primitive of the non-robot bodies, posed in the base frame.

        Named after their link ('cabinet/drawer_top'), with '#k' for the k-th of several.
        """
        c = self.client
        out: list[Obstacle] = []
        for body in sorted(self.names):
            for link in [-1] + list(range(p.getNumJoints(body, physicsClientId=c))):
                if link < 0:
                    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=c)
                else:
                    pos, orn = p.getLinkState(body, link, physicsClientId=c)[:2]
                shapes = p.getCollisionShapeData(body, link, physicsClientId=c)
                for k, shape in enumerate(shapes):
                    kind = _SHAPES.get(shape[2])
                    if kind is None:
                        raise ValueError(f"{self.link_name(body, link)}: only box, cylinder and sphere shapes are supported")
                    dims = shape[3]
                    size = {
                        "box": tuple(d / 2.0 for d in dims),
                        "cylinder": (dims[1], dims[0]),
                        "sphere": (dims[0],),
                    }[kind]
                    wpos, worn = p.multiplyTransforms(pos, orn, shape[5], shape[6])
                    name = self.link_name(body, link) + (f"#{k}" if len(shapes) > 1 else "")
                    out.append(Obstacle(name, kind, size, tuple(wpos), tuple(worn)))
        return out

    @staticmethod
    def owner(obstacle_name: str) -> str:
        """The body or link an obstacle belongs to: 'cabinet/drawer_top#3' -> 'cabinet/drawer_top'."""
        return obstacle_name.split("#", 1)[0]

    def close(self) -> None:
        if p.isConnected(self.client):
            p.disconnect(self.client)
