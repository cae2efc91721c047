"""The data the detector, planner and composer exchange (paper Section 3.2, Algorithm 5).

Frames and units: every position is in the robot base frame (REP-103: x forward, y left,
z up), in metres; gripper openness is 1 open, 0 closed.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from gravmad_core.geometry.pointcloud import depth_to_points


@dataclass(frozen=True)
class GroundTruthObject:
    """A simulator's ground truth of one object, as data (the paper's "Manual" setting).

    position: (3,) AABB centre, extent: (3,) AABB size, base frame, metres. Mirrors
    sim_bridge's ObjectInfo; the sim-side glue converts at the boundary.
    """

    name: str
    position: tuple[float, float, float]
    extent: tuple[float, float, float]
    color: str | None = None
    rgba: tuple[float, float, float, float] | None = None
    attributes: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class CameraView:
    """One RGB-D image: rgb (H, W, 3) uint8, depth (H, W) z-depth in metres (0 = no return),
    K (3, 3) pinhole intrinsics, T_base_cam (4, 4) optical-frame pose in the base frame."""

    name: str
    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    T_base_cam: np.ndarray

    def __post_init__(self) -> None:
        h, w = self.depth.shape
        if self.rgb.shape != (h, w, 3) or self.rgb.dtype != np.uint8:
            raise ValueError(f"{self.name}: rgb must be ({h}, {w}, 3) uint8, got {self.rgb.shape} {self.rgb.dtype}")
        if self.K.shape != (3, 3) or self.T_base_cam.shape != (4, 4):
            raise ValueError(f"{self.name}: K must be (3, 3) and T_base_cam (4, 4)")

    def points(self) -> np.ndarray:
        """(H, W, 3) back-projected points in the base frame; NaN where there is no depth."""
        return depth_to_points(self.depth, self.K, self.T_base_cam)


@dataclass(frozen=True, eq=False)
class Observation:
    """What a detector may look at.

    views: the RGB-D cameras (the som detector); ground_truth: the simulator's objects
    (the manual detector); joint_positions: (7,) rad, lets the som detector remove the
    robot's own points; table_height: the known table top z in metres, if any.
    """

    views: tuple[CameraView, ...] = ()
    ground_truth: tuple[GroundTruthObject, ...] | None = None
    joint_positions: np.ndarray | None = None
    table_height: float | None = None


@dataclass(frozen=True, eq=False)
class SceneObject:
    """One task-relevant object of the scene context.

    kind: the vocabulary noun ('button', 'handle', 'chicken', ...); mark: its Set-of-Mark
    number; position: (3,) centre, extent: (3,) axis-aligned size (base frame, metres);
    attributes: what reasoning needs (e.g. 'placement': 'bottom', 'category': 'meat');
    axis: (3,) unit horizontal long axis when the detector measured one.
    """

    name: str
    mark: int
    kind: str
    position: np.ndarray
    extent: np.ndarray
    color: str | None = None
    attributes: Mapping[str, str] = field(default_factory=dict)
    axis: np.ndarray | None = None

    @property
    def lower(self) -> np.ndarray:
        """(3,) AABB minimum corner."""
        return self.position - self.extent / 2

    @property
    def upper(self) -> np.ndarray:
        """(3,) AABB maximum corner."""
        return self.position + self.extent / 2

    @property
    def volume(self) -> float:
        """AABB volume, m^3 (flat objects count by their footprint)."""
        return float(np.prod(np.maximum(self.extent, 1e-3)))

    def describe(self) -> str:
        attrs = "".join(f" {k}={v}" for k, v in sorted(self.attributes.items()))
        color = f" color={self.color}" if self.color else ""
        p, e = np.round(self.position, 3), np.round(self.extent, 3)
        return f"[{self.mark}] {self.name} ({self.kind}{color}{attrs}) at {p.tolist()} size {e.tolist()}"


@dataclass(frozen=True, eq=False)
class SceneContext:
    """The detector's answer: task-relevant objects and the table height (base frame, m)."""

    objects: tuple[SceneObject, ...]
    table_height: float = 0.0
    source: str = ""
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        names = [o.name for o in self.objects]
        if len(set(names)) != len(names):
            raise ValueError(f"scene object names must be unique, got {names}")

    def get(self, name: str) -> SceneObject:
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(f"no object named {name!r} in the context; objects: {[o.name for o in self.objects]}")

    def of_kind(self, *kinds: str) -> list[SceneObject]:
        """Objects whose kind or category is one of `kinds`, in context order."""
        return [o for o in self.objects if o.kind in kinds or o.attributes.get("category") in kinds]

    def to_prompt(self) -> str:
        """The context as compact JSON for a language model (positions in mm precision)."""
        rows = []
        for o in self.objects:
            row: dict[str, object] = {"name": o.name, "mark": o.mark, "kind": o.kind}
            if o.color:
                row["color"] = o.color
            row.update(dict(o.attributes))
            row["position_m"] = [round(float(v), 3) for v in o.position]
            row["extent_m"] = [round(float(v), 3) for v in o.extent]
            rows.append(row)
        return json.dumps({"table_height_m": round(self.table_height, 3), "objects": rows})

    def describe(self) -> str:
        head = f"scene context ({self.source}, table at z={self.table_height:.3f} m): {len(self.objects)} objects"
        return "\n".join([head] + [f"  warning: {w}" for w in self.warnings]
                         + ["  " + o.describe() for o in self.objects])


@dataclass(frozen=True)
class SubTask:
    """One step of the plan, in words and in the composer's terms.

    action: a composer skill ('press', 'grasp', 'place_on', 'place_beside', 'place_in',
    'pull_open', 'push_shut', 'push_to'); object: the context object acted on;
    reference: the other object the skill needs (surface, target, support), if any.
    """

    action: str
    object: str
    reference: str | None
    text: str


@dataclass(frozen=True, eq=False)
class SubGoal:
    """A sub-goal for the GravMap: g_pos (3,) base frame, metres; gripper openness before
    and at it (1 open, 0 closed); the sub-task's object and reference object (context
    names); whether an object is held once it is reached."""

    position: np.ndarray
    gripper_before: float
    gripper_at: float
    text: str
    object: str
    reference: str | None
    action: str
    holding_after: bool

    def describe(self) -> str:
        p = np.round(self.position, 3).tolist()
        return (f"{self.action:12s} {p} gripper {self.gripper_before:.0f}->{self.gripper_at:.0f}"
                f"{' (holding)' if self.holding_after else ''}: {self.text}")


@dataclass(frozen=True, eq=False)
class Plan:
    """The planner's result. Refused (error set) plans have no sub-goals: nothing runs."""

    instruction: str
    subtasks: tuple[SubTask, ...] = ()
    subgoals: tuple[SubGoal, ...] = ()
    backend: str = ""
    error: str | None = None
    warnings: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return self.error is None

    @staticmethod
    def refused(instruction: str, backend: str, error: str, warnings: Sequence[str] = ()) -> Plan:
        return Plan(instruction=instruction, backend=backend, error=error, warnings=tuple(warnings))

    def describe(self) -> str:
        lines = [f"plan ({self.backend}) for {_quote(self.instruction)}"]
        lines += [f"  warning: {w}" for w in self.warnings]
        if not self.ok:
            return "\n".join(lines + [f"  refused: {self.error}"])
        lines.append("  sub-tasks:")
        lines += [f"    {i + 1}. {t.text}" for i, t in enumerate(self.subtasks)]
        lines.append("  sub-goals (base frame, m):")
        lines += [f"    {i + 1}. {g.describe()}" for i, g in enumerate(self.subgoals)]
        return "\n".join(lines)


def _quote(text: str, limit: int = 120) -> str:
    """A printable, bounded rendering of user text (no control characters reach a log)."""
    shown = text if len(text) <= limit else text[:limit] + f"... ({len(text)} characters)"
    return json.dumps(shown, ensure_ascii=True)
