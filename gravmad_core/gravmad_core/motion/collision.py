"""Collision checking, forward and inverse kinematics of the Panda in a private PyBullet client.

All poses are in the robot base frame (= world frame, robot base at the origin): positions in
metres, orientations as xyzw quaternions; joint values in radians.
"""

from __future__ import annotations

import itertools
from collections.abc import Collection, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pybullet
from scipy.spatial.transform import Rotation

from gravmad_core.motion.panda import (
    ARM_DOF,
    EE_LINK,
    FINGER_JOINTS,
    FINGER_MAX,
    JOINT_LOWER,
    JOINT_UPPER,
    panda_urdf_path,
)

_SIZE_LEN = {"box": 3, "cylinder": 2, "sphere": 1}
_GEOM = {
    "box": pybullet.GEOM_BOX,
    "cylinder": pybullet.GEOM_CYLINDER,
    "sphere": pybullet.GEOM_SPHERE,
}
_BASE_LINK = -1
_PARKED = (0.0, 0.0, -100.0)  # m: where idle obstacle bodies wait, far from anything queried
# Links 6-11 (link7, link8, hand, fingers, grasp target) overlap through fixed joints in the
# stock model, so their pairs are never checked against each other.
_WRIST_LINKS = frozenset(range(6, 12))
# Links a held object is checked against: everything below the hand that holds it.
_ARM_LINKS = frozenset(range(-1, 7))
_ARM_JOINTS = list(range(ARM_DOF))
_IK_POS_TOL = 1e-3  # m, accepted IK position error
_IK_ROT_TOL = 1e-2  # rad, accepted IK orientation error
_IK_ITERATIONS = 100  # PyBullet's null-space solve
_IK_RESIDUAL = 1e-6  # m
_REFINE_ITERATIONS = 15  # projected damped least squares; successes need <= ~10
_REFINE_DAMPING = 1e-2
_REFINE_MAX_STEP = 0.2  # rad per iteration, keeps the linearisation honest


@dataclass(frozen=True)
class Obstacle:
    """A static collision primitive in the world frame.

    ``size``: box half-extents (x, y, z) m, cylinder (radius, height) m with its axis along
    the local z axis, sphere (radius,) m. ``position`` m, ``orientation`` xyzw quaternion.
    """

    name: str
    shape: Literal["box", "cylinder", "sphere"]
    size: tuple[float, ...]
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        if self.shape not in _SIZE_LEN:
            raise ValueError(f"obstacle {self.name!r}: unknown shape {self.shape!r}")
        # Normalise array-likes to float tuples so obstacles stay hashable and comparable.
        for field, n in (("size", _SIZE_LEN[self.shape]), ("position", 3), ("orientation", 4)):
            value = tuple(float(v) for v in np.asarray(getattr(self, field), dtype=float).ravel())
            if len(value) != n:
                raise ValueError(
                    f"obstacle {self.name!r}: {field} needs {n} values, got {len(value)}"
                )
            object.__setattr__(self, field, value)
        if min(self.size) <= 0.0:
            raise ValueError(f"obstacle {self.name!r}: sizes must be positive, got {self.size}")


class CollisionChecker:
    """Validity checks, FK and IK for the Panda against a set of static obstacles.

    Owns a PyBullet DIRECT client of its own: resetting joints in the simulation's client would
    corrupt its dynamics. Not thread-safe; use one checker per process or thread.
    """

    def __init__(self, margin: float = 0.005) -> None:
        """``margin``: minimum clearance in metres between the robot (or a held object) and
        obstacles; robot self-collision is checked at zero clearance on the convex meshes."""
        self.margin = float(margin)
        self._cid: int | None = pybullet.connect(pybullet.DIRECT)
        self._robot = pybullet.loadURDF(
            panda_urdf_path(), useFixedBase=True, physicsClientId=self._cid
        )
        self._self_pairs = self._self_collision_pairs()
        self._obstacles: dict[str, int] = {}
        # Bodies are reused, never removed: PyBullet keeps much of a removed body allocated (its
        # collision shape cannot be freed after it), which grew the point-cloud executor by 0.3 MB
        # an episode. A body no obstacle uses waits out of the way, never queried, for the next
        # obstacle of its shape and size.
        self._idle: dict[tuple, list[int]] = {}
        self._key_of: dict[int, tuple] = {}
        # The held object's primitives: (name, body, position and rotation relative to the EE).
        self._held: list[tuple[str, int, np.ndarray, Rotation]] = []
        self._lifted_off: set[str] = set()  # obstacles the held object may touch (attach)
        self._finger = FINGER_MAX
        self.set_gripper(FINGER_MAX)

    # ----------------------------------------------------------------- lifecycle
    def close(self) -> None:
        """Disconnect the private PyBullet client (idempotent)."""
        if self._cid is not None:
            pybullet.disconnect(physicsClientId=self._cid)
            self._cid = None

    def __enter__(self) -> CollisionChecker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----------------------------------------------------------------- scene
    def set_obstacles(self, obstacles: Iterable[Obstacle]) -> None:
        """Replace the static obstacles (names must be unique)."""
        obstacles = list(obstacles)
        names = [o.name for o in obstacles]
        if len(set(names)) != len(names):
            raise ValueError(f"obstacle names must be unique, got {names}")
        for body in self._obstacles.values():
            self._release_body(body)
        self._obstacles = {o.name: self._take_body(o) for o in obstacles}

    @property
    def obstacle_names(self) -> set[str]:
        """The static obstacles' names."""
        return set(self._obstacles)

    def set_gripper(self, width_per_finger: float) -> None:
        """Set both fingers' opening, m per finger (clipped to 0..FINGER_MAX)."""
        self._finger = float(np.clip(width_per_finger, 0.0, FINGER_MAX))
        for j in FINGER_JOINTS:
            pybullet.resetJointState(self._robot, j, self._finger, physicsClientId=self._cid)

    def attach(self, obstacle_in_world: Obstacle | Iterable[Obstacle], q: np.ndarray, lifted_off: bool = False) -> None:
        """Hold an object (one primitive, or several that form one rigid object such as a cup):
        it moves rigidly with the EE from its pose relative to the EE at configuration ``q``
        (7,) rad. Obstacles of the same names are ignored while held. ``lifted_off``: the
        obstacles the object touches at ``q`` (what it stands on as it is picked up) are ignored
        for the held object, not for the arm."""
        self.detach()
        parts = [obstacle_in_world] if isinstance(obstacle_in_world, Obstacle) else list(obstacle_in_world)
        ee_pos, ee_quat = self.fk(q)
        ee_rot_inv = Rotation.from_quat(ee_quat).inv()
        for part in parts:
            rel_pos = ee_rot_inv.apply(np.asarray(part.position) - ee_pos)
            rel_rot = ee_rot_inv * Rotation.from_quat(part.orientation)
            self._held.append((part.name, self._take_body(part), rel_pos, rel_rot))
        if lifted_off:
            self._lifted_off = self._held_touching()

    @property
    def holding(self) -> bool:
        """Whether an object is held (attach)."""
        return bool(self._held)

    @contextmanager
    def held_set_aside(self) -> Iterator[None]:
        """Within the block the arm is checked alone, as if nothing were held; then held again."""
        held, lifted_off = self._held, self._lifted_off
        self._held, self._lifted_off = [], set()
        try:
            yield
        finally:
            self._held, self._lifted_off = held, lifted_off

    def detach(self) -> None:
        """Release the held object, if any."""
        for _, body, _, _ in self._held:
            self._release_body(body)
        self._held = []
        self._lifted_off = set()

    # ----------------------------------------------------------------- queries
    def is_valid(self, q: np.ndarray, allowed: Collection[str] = ()) -> bool:
        """True if ``q`` (7,) rad is within the joint limits and collision-free.

        Checked: robot links (not the fixed base) and the held object against obstacles within
        ``margin``, except those named in ``allowed``; the held object against the arm below the
        hand; robot self-collision (zero clearance; parent/child pairs and the overlapping pairs
        among links 6-11 excluded).
        """
        return self.why_invalid(q, allowed) is None

    def why_invalid(self, q: np.ndarray, allowed: Collection[str] = ()) -> str | None:
        """None if ``q`` is valid (see is_valid), else a short human-readable reason."""
        q = np.asarray(q, dtype=float)
        if q.shape != (ARM_DOF,):
            raise ValueError(f"expected a ({ARM_DOF},) joint vector, got shape {q.shape}")
        out = (q < JOINT_LOWER) | (q > JOINT_UPPER)
        if out.any():
            j = int(np.argmax(out))
            return f"joint {j} = {q[j]:.4f} rad outside [{JOINT_LOWER[j]}, {JOINT_UPPER[j]}]"
        self._set_arm(q)
        cid, robot = self._cid, self._robot
        held_names = {name for name, _, _, _ in self._held}
        for name, body in self._obstacles.items():
            if name in allowed or name in held_names:
                continue
            for c in pybullet.getClosestPoints(robot, body, self.margin, physicsClientId=cid):
                # The base is fixed: an obstacle touching it (the table) cannot be avoided.
                if c[3] != _BASE_LINK:
                    return f"robot link {c[3]} within {self.margin} m of obstacle {name!r}"
        if self._held:
            reason = self._held_collision(allowed, held_names)
            if reason is not None:
                return reason
        for a, b in self._self_pairs:
            if pybullet.getClosestPoints(robot, robot, 0.0, a, b, physicsClientId=cid):
                return f"self-collision between links {a} and {b}"
        return None

    def touching(self, q: np.ndarray) -> set[str]:
        """Names of the obstacles within ``margin`` of a robot link (not the fixed base) or of the
        held object at ``q`` (7,) rad."""
        self._set_arm(np.asarray(q, dtype=float))
        near_arm = {name for name, body in self._obstacles.items()
                    if any(c[3] != _BASE_LINK for c in pybullet.getClosestPoints(self._robot, body, self.margin,
                                                                              physicsClientId=self._cid))}
        return near_arm | self._held_touching()

    def _place_held(self) -> None:
        """Pose the held object's bodies with the EE at the arm's current configuration."""
        ee_pos, ee_quat = self._ee_pose()
        ee_rot = Rotation.from_quat(ee_quat)
        for _, body, rel_pos, rel_rot in self._held:
            pybullet.resetBasePositionAndOrientation(
                body, ee_pos + ee_rot.apply(rel_pos), (ee_rot * rel_rot).as_quat(), physicsClientId=self._cid)

    def _held_touching(self) -> set[str]:
        """Names of the obstacles within ``margin`` of the held object, the arm as it is set."""
        self._place_held()
        return {name for name, other in self._obstacles.items()
                if any(pybullet.getClosestPoints(body, other, self.margin, physicsClientId=self._cid)
                       for _, body, _, _ in self._held)}

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """EE_LINK pose at ``q`` (7,) rad: position (3,) m and xyzw quaternion (4,)."""
        self._set_arm(np.asarray(q, dtype=float))
        return self._ee_pose()

    def ik(
        self,
        pos: np.ndarray,
        quat: np.ndarray,
        rng: np.random.Generator | None,
        n_seeds: int = 8,
        q_hint: np.ndarray | None = None,
        allowed: Collection[str] = (),
    ) -> list[np.ndarray]:
        """Collision-free, limit-respecting joint solutions (7,) rad placing EE_LINK at ``pos`` (m)
        with orientation ``quat`` (xyzw).

        Seeds are ``q_hint`` (if given) then uniform random configurations from ``rng`` (may be
        None when ``q_hint`` alone fills ``n_seeds``). Each solution is within 1 mm / 0.01 rad of
        the target by FK. Duplicates are dropped; sorted by joint distance to ``q_hint``.
        """
        pos = np.asarray(pos, dtype=float)
        target = Rotation.from_quat(quat)
        seeds: list[np.ndarray] = []
        if q_hint is not None:
            q_hint = np.asarray(q_hint, dtype=float)
            seeds.append(np.clip(q_hint, JOINT_LOWER, JOINT_UPPER))
        if len(seeds) < n_seeds and rng is None:
            raise ValueError("ik needs an rng for random seeds")
        while len(seeds) < n_seeds:
            seeds.append(rng.uniform(JOINT_LOWER, JOINT_UPPER))
        solutions: list[np.ndarray] = []
        for seed in seeds:
            q = self._ik_from_seed(pos, target, seed)
            if q is None or any(np.max(np.abs(q - s)) < 1e-3 for s in solutions):
                continue
            if self.is_valid(q, allowed):
                solutions.append(q)
        if q_hint is not None:
            solutions.sort(key=lambda s: float(np.linalg.norm(s - q_hint)))
        return solutions

    # ----------------------------------------------------------------- internals
    def _self_collision_pairs(self) -> list[tuple[int, int]]:
        """Link pairs to check for self-collision: links with geometry, not parent/child,
        not both in the overlapping wrist/hand group."""
        cid, robot = self._cid, self._robot
        n_joints = pybullet.getNumJoints(robot, physicsClientId=cid)
        links = [
            link
            for link in range(-1, n_joints)
            if pybullet.getCollisionShapeData(robot, link, physicsClientId=cid)
        ]
        parent = {
            j: pybullet.getJointInfo(robot, j, physicsClientId=cid)[16] for j in range(n_joints)
        }
        return [
            (a, b)
            for a, b in itertools.combinations(links, 2)
            if parent[b] != a and not (a in _WRIST_LINKS and b in _WRIST_LINKS)
        ]

    def _take_body(self, o: Obstacle) -> int:
        """A body for obstacle ``o``, at its pose: an idle one of its shape and size, else a new one."""
        key = (o.shape, o.size)
        idle = self._idle.get(key)
        if idle:
            body = idle.pop()
            pybullet.resetBasePositionAndOrientation(body, o.position, o.orientation, physicsClientId=self._cid)
            return body
        body = self._create_body(o)
        self._key_of[body] = key
        return body

    def _release_body(self, body: int) -> None:
        pybullet.resetBasePositionAndOrientation(body, _PARKED, (0.0, 0.0, 0.0, 1.0), physicsClientId=self._cid)
        self._idle.setdefault(self._key_of[body], []).append(body)

    def _create_body(self, o: Obstacle) -> int:
        cid = self._cid
        if o.shape == "box":
            kwargs = {"halfExtents": o.size}
        elif o.shape == "cylinder":
            kwargs = {"radius": o.size[0], "height": o.size[1]}
        else:
            kwargs = {"radius": o.size[0]}
        shape = pybullet.createCollisionShape(_GEOM[o.shape], physicsClientId=cid, **kwargs)
        return pybullet.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=shape,
            basePosition=o.position,
            baseOrientation=o.orientation,
            physicsClientId=cid,
        )

    def _set_arm(self, q: np.ndarray) -> None:
        # One call for all arm joints: ~4x cheaper than seven resetJointState calls.
        pybullet.resetJointStatesMultiDof(
            self._robot, _ARM_JOINTS, [[v] for v in q.tolist()], physicsClientId=self._cid
        )

    def _ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        state = pybullet.getLinkState(
            self._robot, EE_LINK, computeForwardKinematics=True, physicsClientId=self._cid
        )
        return np.array(state[4]), np.array(state[5])

    def _held_collision(self, allowed: Collection[str], held_names: set[str]) -> str | None:
        cid = self._cid
        self._place_held()
        for name, body, _, _ in self._held:
            for other_name, other in self._obstacles.items():
                if other_name in allowed or other_name in held_names or other_name in self._lifted_off:
                    continue
                if pybullet.getClosestPoints(body, other, self.margin, physicsClientId=cid):
                    return f"held object {name!r} within {self.margin} m of obstacle {other_name!r}"
            for c in pybullet.getClosestPoints(body, self._robot, self.margin, physicsClientId=cid):
                if c[4] in _ARM_LINKS:
                    return f"held object {name!r} within {self.margin} m of robot link {c[4]}"
        return None

    def _ik_from_seed(
        self, pos: np.ndarray, target: Rotation, seed: np.ndarray
    ) -> np.ndarray | None:
        """One IK solve from ``seed``: PyBullet's null-space IK (limits, rest pose = seed), then a
        refinement without null space; None unless it meets the tolerances within the limits."""
        cid, robot = self._cid, self._robot
        lower = [*JOINT_LOWER, 0.0, 0.0]
        upper = [*JOINT_UPPER, FINGER_MAX, FINGER_MAX]
        self._set_arm(seed)
        q = pybullet.calculateInverseKinematics(
            robot,
            EE_LINK,
            pos,
            target.as_quat(),
            lowerLimits=lower,
            upperLimits=upper,
            jointRanges=[u - l for l, u in zip(lower, upper)],
            restPoses=[*seed, self._finger, self._finger],
            maxNumIterations=_IK_ITERATIONS,
            residualThreshold=_IK_RESIDUAL,
            physicsClientId=cid,
        )
        return self._refine(np.clip(q[:ARM_DOF], JOINT_LOWER, JOINT_UPPER), pos, target)

    def _refine(self, q: np.ndarray, pos: np.ndarray, target: Rotation) -> np.ndarray | None:
        """Damped least squares on the 6-D pose error, projected onto the joint limits.

        PyBullet's own solver without null space ignores the limits and wanders off (up to ~2 rad
        here) when the null-space answer sits at a limit; clamping every step avoids that.
        """
        cid, robot = self._cid, self._robot
        zeros = [0.0] * (ARM_DOF + len(FINGER_JOINTS))
        for _ in range(_REFINE_ITERATIONS):
            self._set_arm(q)
            ee_pos, ee_quat = self._ee_pose()
            err_pos = pos - ee_pos
            err_rot = (target * Rotation.from_quat(ee_quat).inv()).as_rotvec()  # world frame
            pos_err, rot_err = float(np.linalg.norm(err_pos)), float(np.linalg.norm(err_rot))
            if pos_err < 0.01 * _IK_POS_TOL and rot_err < 0.01 * _IK_ROT_TOL:
                return q
            lin, ang = pybullet.calculateJacobian(
                robot,
                EE_LINK,
                [0.0, 0.0, 0.0],
                [*q, self._finger, self._finger],
                zeros,
                zeros,
                physicsClientId=cid,
            )
            jac = np.vstack([np.asarray(lin)[:, :ARM_DOF], np.asarray(ang)[:, :ARM_DOF]])
            err = np.concatenate([err_pos, err_rot])
            dq = jac.T @ np.linalg.solve(jac @ jac.T + _REFINE_DAMPING**2 * np.eye(6), err)
            dq *= min(1.0, _REFINE_MAX_STEP / max(float(np.max(np.abs(dq))), 1e-12))
            q = np.clip(q + dq, JOINT_LOWER, JOINT_UPPER)
        self._set_arm(q)
        ee_pos, ee_quat = self._ee_pose()
        pos_ok = np.linalg.norm(pos - ee_pos) < _IK_POS_TOL
        rot_ok = (target * Rotation.from_quat(ee_quat).inv()).magnitude() < _IK_ROT_TOL
        return q if pos_ok and rot_ok else None
