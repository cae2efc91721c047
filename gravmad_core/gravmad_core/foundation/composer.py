"""The Composer: a sub-task -> a sub-goal position defined relative to objects + gripper openness.

The paper's composer writes code calling get_cost_map('a point 30cm into the topmost
drawer handle') and get_gripper_map('close everywhere'). Here both backends answer with a
TargetSpec (data): an anchor point of a context object, an offset, an optional move along
the drawer's outward normal or towards another object, an optional absolute height, and
the gripper openness before and at the sub-goal. `realize` turns it into a SubGoal from the
context geometry; the offline composer builds specs from the skills below.

Frames and units: base frame, metres; gripper 1 open, 0 closed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from gravmad_core.geometry.workspace import WORKSPACE

from .context import SceneContext, SceneObject, SubGoal, SubTask

# Skill parameters (metres). The fingertip figures are the Panda's closed fingers.
GRASP_DEPTH = 0.018  # the fingers close this far below an object's top face (not below its centre)
PLACE_CLEARANCE = 0.01  # a released object's bottom starts this far above the surface
BESIDE_CLEARANCE = 0.13  # gap between a support's edge and the spot "to the side" of it
BESIDE_SIDE = -1.0  # "to the side" is towards -y (the robot's right), where this suite's experts set things down
PULL_DISTANCE = 0.17  # how far a drawer is pulled out along its outward normal
PULL_FOR_ITEM = 0.21  # ... when an item goes into it: room for the hand that holds the item over the tray
FINGERTIP_REACH = 0.015  # closed fingertips reach this far beyond the grasp point (horizontal)
SHUT_MARGIN = 0.01  # push a drawer in to this far from fully closed (the cabinet stops the rest)
FINGER_HALF_THICKNESS = 0.012  # closed fingers' half size along a push
# Where a push starts (the slide_block and close_drawer experts' spots): the fingers' centre
# this far behind the object's near side, so that they come up to it at speed along the push ...
PUSH_RUN_UP = 0.03
# ... or this far out along a drawer's outward normal from its handle.
PUSH_SHUT_STANDOFF = 0.08
CLOSED_OPENING = 0.02  # a drawer out by less than this counts as closed
NEST_GAP = 0.025  # a cup going into another is let go with its bottom this far above where it comes to rest
NEST_RISE = 0.028  # a cup nested in another stands this much higher than it (the task suite's cups)
POUR_BACK = 0.035  # m: a cup is tipped from this far short of the target's axis (towards the robot) ...
POUR_ABOVE = 0.08  # ... and this far above the target's rim (the mouth turns away from the robot)
DRAWER_DROP_OUT = 0.07  # m along the drawer's outward normal from its (closed) handle: where an item is let go
# ... with the hand this far along the drawer's width away from the robot: the hand is tilted
# out of the cabinet (to reach down past the handles) and its palm stays between the tray's walls.
DRAWER_DROP_SHIFT = 0.04
# A ring (a square frame) is gripped on its wall nearest the robot, this far from its centre
# (the task suite's ring: a 7 cm hole in 3 cm walls), and let go around its spoke with its
# bottom this far below the spoke's top.
RING_GRIP = 0.05
RING_ENGAGE = 0.005
# What is screwed onto or into a support (a lid on a jar, a bulb in a lamp) is put down in
# its seat, not dropped from PLACE_CLEARANCE: the turn that follows counts only while it is
# seated. kind -> how far below the support's top the seat is (the task suite's lamp: a
# 2.5 cm deep socket); the hand holds the object this far above it.
SEAT_DEPTHS = {"jar": 0.0, "lamp": 0.025}
SEAT_CLEARANCE = 0.003
# A press: the hand goes this far below a button's top, the closed fingertips (8 mm past it)
# pushing the cap 11 mm (the task suite's buttons: 12 mm of travel, pressed past 6), as the
# experts press.
PRESS_INTO = 0.003

ACTIONS: dict[str, tuple[float, float, bool]] = {
    # action: (gripper before, gripper at, holding after)
    "press": (0.0, 0.0, False),
    "grasp": (1.0, 0.0, True),
    "place_on": (0.0, 1.0, False),
    "place_beside": (0.0, 1.0, False),
    "place_in": (0.0, 1.0, False),
    "pull_open": (0.0, 1.0, False),  # pulled with closed fingers, released on arrival
    "push_start": (0.0, 0.0, False),  # where a push_shut or push_to starts, fingers closed
    "push_shut": (0.0, 0.0, False),
    "push_to": (0.0, 0.0, False),
    "pour": (0.0, 0.0, True),  # tipped over the target, still held
}
NESTING_KINDS = ("cup",)  # objects that go into one another of their kind
FRAME_KINDS = ("ring",)  # objects with a hole, gripped on their wall and dropped around their support
COMPARTMENT_KINDS = ("slot", "well")  # what is put in one stands on its floor, not on its top


class ComposeError(ValueError):
    """A sub-task cannot be turned into a sub-goal in this scene; the message says why."""


@dataclass(frozen=True)
class TargetSpec:
    """Where a sub-goal is, relative to context objects (the composer's answer, as data).

    anchor: 'center', 'top' (centre of the top face), 'bottom' or 'grasp' (the centre,
    raised to GRASP_DEPTH below the top face); offset: (3,) metres added in the base frame;
    direction: move `distance` metres along the object's drawer 'outward'/'inward' normal or
    'toward' the object `toward` (horizontally); z: an absolute height that replaces the
    anchor's, metres.
    """

    object: str
    anchor: Literal["center", "top", "bottom", "grasp"] = "center"
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    direction: Literal["none", "outward", "inward", "toward"] = "none"
    toward: str | None = None
    distance: float = 0.0
    z: float | None = None
    gripper_before: float = 1.0
    gripper_at: float = 1.0


def anchor_point(o: SceneObject, anchor: str) -> np.ndarray:
    """(3,) the anchor point of an object, base frame."""
    if anchor == "center":
        return o.position.copy()
    if anchor == "top":
        return np.array([o.position[0], o.position[1], o.upper[2]])
    if anchor == "bottom":
        return np.array([o.position[0], o.position[1], o.lower[2]])
    if anchor == "grasp":
        return np.array([o.position[0], o.position[1], max(o.position[2], o.upper[2] - GRASP_DEPTH)])
    raise ComposeError(f"unknown anchor {anchor!r}; known: center, top, bottom, grasp")


def _horizontal_unit(v: np.ndarray) -> np.ndarray | None:
    v = np.array([v[0], v[1], 0.0])
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else None


def drawer_state(handle: SceneObject, ctx: SceneContext) -> tuple[np.ndarray, float]:
    """The outward normal (3,) of the drawer a handle belongs to and how far it is out (m).

    A drawer that is out shows as an offset from its closed siblings (drawer links or, in
    a detected scene, the other handles): that offset gives both. With all drawers closed,
    the normal is perpendicular to the handle's long axis when it was measured, else the
    direction from the cabinet's centre to the handle; it points away from the cabinet or,
    with no cabinet in the context, towards the robot (drawers face the robot to be used).
    """
    placement = handle.attributes.get("placement")
    drawers = [o for o in ctx.of_kind("drawer") if "placement" in o.attributes]
    own = [d for d in drawers if d.attributes["placement"] == placement]
    if own:
        mine, siblings = own[0].position, [d.position for d in drawers if d is not own[0]]
    else:
        mine = handle.position
        siblings = [h.position for h in ctx.of_kind("handle") if h is not handle]
    offsets = [mine - s for s in siblings]
    out_offsets = [d for d in offsets if np.linalg.norm(d[:2]) >= CLOSED_OPENING]
    cabinets = ctx.of_kind("cabinet")
    cabinet = min(cabinets, key=lambda c: np.linalg.norm(c.position[:2] - handle.position[:2])) if cabinets else None
    if out_offsets and len(out_offsets) == len(offsets):
        # every sibling is further in: this drawer is out by the (median) offset
        mean = np.mean([d[:2] for d in out_offsets], axis=0)
        out = _horizontal_unit(mean)
        opening = float(np.median([float(np.dot(d[:2], out[:2])) for d in out_offsets]))
        return out, opening
    out = None
    if handle.axis is not None:
        out = _horizontal_unit(np.array([-handle.axis[1], handle.axis[0], 0.0]))
    elif cabinet is not None:
        out = _horizontal_unit(handle.position - cabinet.position)
    if out is None:
        raise ComposeError(f"cannot tell which way the drawer of {handle.name} opens (no cabinet in the context)")
    away = handle.position[:2] - cabinet.position[:2] if cabinet is not None else -handle.position[:2]
    if np.dot(away, out[:2]) < 0:
        out = -out
    return out, 0.0


def realize(spec: TargetSpec, subtask: SubTask, ctx: SceneContext) -> SubGoal:
    """The sub-goal of a spec in this scene (ComposeError when it names unknown objects,
    is not finite, or leaves the workspace)."""
    obj = _get(ctx, spec.object)
    point = anchor_point(obj, spec.anchor)
    if spec.direction in ("outward", "inward"):
        if obj.kind != "handle":
            raise ComposeError(f"'{spec.direction}' needs a drawer handle, not {obj.name} ({obj.kind})")
        out, _ = drawer_state(obj, ctx)
        point = point + (spec.distance if spec.direction == "outward" else -spec.distance) * out
    elif spec.direction == "toward":
        if spec.toward is None:
            raise ComposeError("'toward' needs the object to move towards")
        u = _horizontal_unit(_get(ctx, spec.toward).position - point)
        if u is None:
            raise ComposeError(f"{spec.toward} is directly above or below {obj.name}: no direction")
        point = point + spec.distance * u
    elif spec.direction != "none":
        raise ComposeError(f"unknown direction {spec.direction!r}")
    point = point + np.asarray(spec.offset, dtype=float)
    if spec.z is not None:
        point[2] = spec.z
    if not np.all(np.isfinite(point)):
        raise ComposeError(f"the sub-goal of {subtask.text!r} is not a finite position")
    if not WORKSPACE.contains(point):
        raise ComposeError(
            f"the sub-goal of {subtask.text!r} at {np.round(point, 3).tolist()} m is outside the workspace "
            f"{WORKSPACE.lower}..{WORKSPACE.upper}"
        )
    for g in (spec.gripper_before, spec.gripper_at):
        if g not in (0.0, 1.0):
            raise ComposeError(f"gripper openness must be 0 or 1, got {g}")
    if subtask.action not in ACTIONS:
        raise ComposeError(f"unknown action {subtask.action!r}; known: {', '.join(ACTIONS)}")
    holding = ACTIONS[subtask.action][2]
    return SubGoal(position=point, gripper_before=float(spec.gripper_before), gripper_at=float(spec.gripper_at),
                   text=subtask.text, object=subtask.object, reference=subtask.reference, action=subtask.action,
                   holding_after=holding)


def _get(ctx: SceneContext, name: str) -> SceneObject:
    try:
        return ctx.get(name)
    except KeyError as e:
        raise ComposeError(str(e.args[0])) from None


def grasp_height(o: SceneObject) -> float:
    """How far above an object's bottom the fingers hold it (m), by the grasp anchor."""
    return float(anchor_point(o, "grasp")[2] - o.lower[2])


def _extent_along(o: SceneObject, u: np.ndarray) -> float:
    """Half the object's AABB size along the horizontal unit vector u."""
    return float(np.abs(u[:2]) @ (o.extent[:2] / 2))


def grip_offset(o: SceneObject) -> tuple[float, float, float]:
    """(3,) m from an object's grasp anchor to where the fingers close on it: a frame's
    wall nearest the robot (the base frame's origin is under the robot); zero otherwise."""
    if o.kind not in FRAME_KINDS:
        return (0.0, 0.0, 0.0)
    u = _horizontal_unit(-o.position)
    if u is None:
        return (0.0, 0.0, 0.0)
    return (float(u[0] * RING_GRIP), float(u[1] * RING_GRIP), 0.0)


def offline_spec(subtask: SubTask, ctx: SceneContext, later: Sequence[SubTask] = ()) -> TargetSpec:
    """The skill library: the TargetSpec of each action from the objects' geometry; `later`:
    the plan's sub-tasks after this one (a drawer is pulled further for an item to go in)."""
    if subtask.action not in ACTIONS:
        raise ComposeError(f"unknown action {subtask.action!r}; known: {', '.join(ACTIONS)}")
    before, at, _ = ACTIONS[subtask.action]
    obj = _get(ctx, subtask.object)
    ref = _get(ctx, subtask.reference) if subtask.reference else None
    g = dict(gripper_before=before, gripper_at=at)
    a = subtask.action
    if a == "press":
        return TargetSpec(obj.name, "top", offset=(0.0, 0.0, -PRESS_INTO), **g)
    if a == "grasp":
        return TargetSpec(obj.name, "grasp", offset=grip_offset(obj), **g)
    if a == "pull_open":
        for_item = any(t.action == "place_in" and t.reference == obj.name for t in later)
        return TargetSpec(obj.name, "center", direction="outward", distance=PULL_FOR_ITEM if for_item else PULL_DISTANCE,
                          **g)
    if a == "push_start" and ref is None:
        # in front of a drawer's handle: the start of its push_shut
        return TargetSpec(obj.name, "center", direction="outward", distance=PUSH_SHUT_STANDOFF, **g)
    if a == "push_shut":
        _, opening = drawer_state(obj, ctx)
        if opening < CLOSED_OPENING:
            placement = obj.attributes.get("placement", "")
            raise ComposeError(f"the {placement + ' ' if placement else ''}drawer is closed already")
        return TargetSpec(obj.name, "center", direction="inward",
                          distance=opening - SHUT_MARGIN - FINGERTIP_REACH, **g)
    if ref is None:
        raise ComposeError(f"{a} needs a reference object")
    if a in ("place_on", "place_in") and obj.kind == ref.kind and obj.kind in NESTING_KINDS:
        return TargetSpec(ref.name, "bottom", offset=(0.0, 0.0, grasp_height(obj) + NEST_RISE + NEST_GAP), **g)
    if a in ("place_on", "place_in") and ref.kind in SEAT_DEPTHS:
        seat = SEAT_CLEARANCE - SEAT_DEPTHS[ref.kind]
        return TargetSpec(ref.name, "top", offset=(0.0, 0.0, grasp_height(obj) + seat), **g)
    if a in ("place_on", "place_in") and obj.kind in FRAME_KINDS:
        # the hand keeps its grip offset; the frame's hole goes around the support's top
        dx, dy, _ = grip_offset(obj)
        return TargetSpec(ref.name, "top", offset=(dx, dy, grasp_height(obj) - RING_ENGAGE), **g)
    if a in ("place_on", "place_in") and ref.kind in COMPARTMENT_KINDS:
        return TargetSpec(ref.name, "bottom", offset=(0.0, 0.0, grasp_height(obj) + PLACE_CLEARANCE), **g)
    if a == "place_in" and ref.kind == "handle":
        # into the (pulled out) drawer of that handle, level with the handle, DRAWER_DROP_OUT
        # out from where the handle is when the drawer is closed
        out, opening = drawer_state(ref, ctx)
        across = np.array([-out[1], out[0], 0.0])
        if np.dot(across[:2], ref.position[:2]) < 0:
            across = -across
        return TargetSpec(ref.name, "center", offset=tuple((DRAWER_DROP_SHIFT * across).tolist()), direction="outward",
                          distance=DRAWER_DROP_OUT - opening, **g)
    if a in ("place_on", "place_in"):
        return TargetSpec(ref.name, "top", offset=(0.0, 0.0, grasp_height(obj) + PLACE_CLEARANCE), **g)
    if a == "pour":
        return TargetSpec(ref.name, "top", offset=(-POUR_BACK, 0.0, POUR_ABOVE), **g)
    if a == "place_beside":
        # On the table beside the support, clear of its edge: on the BESIDE_SIDE side, the other
        # only where that spot leaves the workspace, so that the spot moves with the support
        # (choosing the side nearer the robot's midline made it jump 56 cm as the support crossed it).
        reach = ref.extent[1] / 2 + BESIDE_CLEARANCE
        side = BESIDE_SIDE if WORKSPACE.contains(ref.position + [0.0, BESIDE_SIDE * reach, 0.0]) else -BESIDE_SIDE
        z = ctx.table_height + grasp_height(obj) + PLACE_CLEARANCE
        return TargetSpec(ref.name, "center", offset=(0.0, side * reach, 0.0), z=z, **g)
    if a in ("push_start", "push_to"):
        u = _horizontal_unit(ref.position - obj.position)  # the push's direction
        if u is None:
            raise ComposeError(f"{obj.name} is on {ref.name} already")
        behind = _extent_along(obj, u) + FINGER_HALF_THICKNESS
        if a == "push_start":
            # behind the object on the side away from the reference, at its centre's height
            return TargetSpec(obj.name, "center", offset=tuple((-(behind + PUSH_RUN_UP) * u).tolist()), **g)
        # The fingers stop behind the object's far side when it covers the target centre.
        return TargetSpec(ref.name, "center", direction="toward", toward=obj.name, distance=behind,
                          z=float(obj.position[2]), **g)
    raise ComposeError(f"no skill for {a!r}")


def drawer_moved(ctx: SceneContext, handle: SceneObject, action: str, goal: np.ndarray) -> SceneContext:
    """The scene after a 'pull_open' or 'push_shut' of a handle to the sub-goal `goal` (3,):
    the handle and its drawer moved along the drawer's outward normal (out to the sub-goal, or
    in to SHUT_MARGIN from closed: the cabinet stops it), so that a later sub-goal on that
    drawer ('open and then close it') sees it so."""
    out, opening = drawer_state(handle, ctx)
    distance = float(np.dot(goal - handle.position, out)) if action == "pull_open" else SHUT_MARGIN - opening
    placement = handle.attributes.get("placement")
    moving = {handle.name} | {d.name for d in ctx.of_kind("drawer")
                              if placement and d.attributes.get("placement") == placement}
    return dataclasses.replace(ctx, objects=tuple(
        dataclasses.replace(o, position=o.position + distance * out) if o.name in moving else o
        for o in ctx.objects))


def placed_object(obj: SceneObject, support: SceneObject, goal: np.ndarray, action: str) -> SceneObject:
    """Where a placing sub-goal at `goal` (3,) leaves `obj`: under the hand, resting on (or,
    for cups, nested in) `support`; a drawer's item and a set-down beside land on their floor."""
    if obj.kind == support.kind and obj.kind in NESTING_KINDS:
        bottom = float(support.lower[2]) + NEST_RISE
    elif support.kind in SEAT_DEPTHS:
        bottom = float(support.upper[2]) - SEAT_DEPTHS[support.kind]
    elif action == "place_beside" or support.kind == "handle":
        bottom = float(goal[2]) - grasp_height(obj) - PLACE_CLEARANCE
    else:
        bottom = float(support.upper[2])
    position = np.array([goal[0], goal[1], bottom + obj.extent[2] / 2])
    return dataclasses.replace(obj, position=position)
