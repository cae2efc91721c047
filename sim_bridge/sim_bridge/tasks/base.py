"""The task API, in the spirit of RLBench: scene, instruction, success, ground truth, expert."""

from __future__ import annotations

import abc
import enum
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from ..world.world import World


class TaskKind(enum.Enum):
    """How sub-goal keyposes are discovered (paper Algorithm 4)."""

    GRASPING = "grasping"  # gripper changes or touch changes mark sub-goals
    TOUCH = "touch"  # touch without grasping: touch changes only


@dataclass(frozen=True)
class ObjectInfo:
    """Ground truth of one task-relevant object: the paper's "Manual" context."""

    name: str
    position: tuple[float, float, float]  # base frame, metres (AABB centre)
    extent: tuple[float, float, float]  # AABB size, metres
    color: str | None = None
    rgba: tuple[float, float, float, float] | None = None
    attributes: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Waypoint:
    """One expert step: move the grasp target to a pose, then set the gripper.

    position: base frame, metres; orientation: xyzw quaternion of the grasp-target link.
    motion: 'plan' = collision-free joint-space plan; 'linear' = straight Cartesian line.
    allowed: bodies the move may touch (the handle being grasped, the button pressed).
    recovery: a correction the expert makes when the world went astray (gripping a block
        again that stuck to a finger), not a step of the task: never a sub-goal.
    """

    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    gripper: Literal["open", "close"]
    motion: Literal["plan", "linear"] = "plan"
    allowed: tuple[str, ...] = ()
    recovery: bool = False


def top_down(yaw: float = 0.0) -> tuple[float, float, float, float]:
    """Grasp-target orientation pointing straight down (hand z = -z), turned by yaw about z.

    At yaw 0 the fingers close along the base y axis. The two fingers are alike, so yaw is
    wrapped into [-pi/2, pi/2): that keeps the last wrist joint away from its limits.
    """
    yaw = (yaw + np.pi / 2) % np.pi - np.pi / 2
    return tuple(Rotation.from_euler("xz", [np.pi, yaw]).as_quat())


def facing_forward(yaw: float = 0.0) -> tuple[float, float, float, float]:
    """Approach horizontally along +x turned by yaw about z, fingers closing vertically.

    The two fingers are alike, so of the two hand rolls that do this the one with the hand's
    x axis pointing away from the robot (as at the home pose) is chosen: it keeps the last
    wrist joint away from its limits.
    """
    # Columns are the hand axes in the base frame: x = +y, y (finger axis) = +z, z = +x.
    base = Rotation.from_matrix(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    hand = Rotation.from_euler("z", yaw) * base
    if hand.as_matrix()[0, 0] < 0.0:
        hand = hand * Rotation.from_euler("z", np.pi)
    return tuple(hand.as_quat())


JITTER_ENV = "GRAVMAD_SIM_JITTER_M"
JITTER_STREAM = 7919  # the jitter's RNG stream, apart from the task's


def jitter_from_env() -> float:
    """The test-only jitter of every new scene's bodies (m per axis), from GRAVMAD_SIM_JITTER_M;
    0 when it is unset. Running the tests with e.g. 1e-6 finds a test that relies on one seed's
    physical accident, which another CPU's float rounding would not repeat."""
    text = os.environ.get(JITTER_ENV, "").strip()
    try:
        amount = float(text) if text else 0.0
    except ValueError:
        raise ValueError(f"{JITTER_ENV} must be a length in metres, got {text!r}") from None
    if not 0.0 <= amount <= 0.01:
        raise ValueError(f"{JITTER_ENV} must be in 0..0.01 m, got {amount}")
    return amount


class LayoutError(RuntimeError):
    """A scene's objects do not fit on the table under its layout constraints."""


class Task(abc.ABC):
    """A task builds its scene for (variation, seed) in a World with its own seeded RNG."""

    name: ClassVar[str]
    kind: ClassVar[TaskKind]
    variation_count: ClassVar[int]
    max_steps: ClassVar[int] = 25

    def __init__(self, world: World, variation: int, seed: int) -> None:
        if not 0 <= variation < self.variation_count:
            raise ValueError(
                f"{self.name}: variation {variation} out of range 0..{self.variation_count - 1}"
            )
        self.world = world
        self.variation = variation
        self.seed = seed
        self.rng = np.random.default_rng([seed, variation])
        world.reset()
        try:
            self.build()
        except LayoutError as e:
            raise LayoutError(f"{self.name} variation {variation} seed {seed}: {e}") from e
        self._instruction = str(self.rng.choice(self.instructions()))
        self._jitter(jitter_from_env())
        self.settle()

    def _jitter(self, amount: float) -> None:
        """Shift every body by up to `amount` (m) per axis, from an RNG of its own (the task's
        draws stay the same): a test of a physical situation must not hang on the last bits."""
        if amount == 0.0:
            return
        rng = np.random.default_rng([self.seed, self.variation, JITTER_STREAM])
        c = self.world.client
        for body in sorted(self.world.names):
            pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=c)
            p.resetBasePositionAndOrientation(body, np.asarray(pos) + rng.uniform(-amount, amount, 3), orn,
                                              physicsClientId=c)

    def settle(self, ticks: int = 4) -> None:
        """Let the new scene come to rest before anything is observed."""
        for _ in range(ticks):
            self.world.tick()

    @property
    def instruction(self) -> str:
        """The phrasing chosen for this episode (seeded)."""
        return self._instruction

    @abc.abstractmethod
    def build(self) -> None:
        """Add the objects of variation `self.variation` to the world, sampled with self.rng."""

    @abc.abstractmethod
    def instructions(self) -> list[str]:
        """Every phrasing of this variation's instruction (the paper's template first)."""

    @abc.abstractmethod
    def success(self) -> bool:
        """Whether the task is done, from the simulator state."""

    @abc.abstractmethod
    def objects(self) -> list[ObjectInfo]:
        """Ground truth of the task-relevant objects, now."""

    @abc.abstractmethod
    def expert(self) -> Iterator[Waypoint]:
        """The scripted demonstration; a generator so later steps can read the state."""

    def object_info(self, name: str, color: str | None = None,
                    rgba: tuple[float, float, float, float] | None = None, link: int | None = None,
                    **attributes: str) -> ObjectInfo:
        """ObjectInfo of a registered body (or one of its links) from its current AABB."""
        lo, hi = self.world.aabb(self.world.body(name), link)
        return ObjectInfo(
            name=name if link is None else self.world.link_name(self.world.body(name), link),
            position=tuple(((lo + hi) / 2).tolist()),
            extent=tuple((hi - lo).tolist()),
            color=color, rgba=rgba, attributes=dict(attributes),
        )
