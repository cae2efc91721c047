"""Glue between the simulated tasks and gravmad_core.foundation (detector, planner, composer).

The core never imports the simulator; this module converts at the boundary: observations
(the four cameras, the robot's joints, ground truth as data), the reference sub-goals of
a task's expert, whether the gripper holds something, and the ground-truth labels of the
som detector's marks (from the segmentation images, for scoring only: never an input).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
import pybullet as p

from gravmad_core.foundation.context import CameraView, GroundTruthObject, Observation, SceneContext
from gravmad_core.foundation.som import Segmentation
from gravmad_core.foundation.vocabulary import kind_for_name

from .tasks import CORE_TASKS, Task, TaskKind, Waypoint
from .tasks.blocks import ConditionBlock, StackBlocks
from .tasks.bulb import LightBulbIn
from .tasks.button_shapes import PushButtonsShape
from .tasks.buttons import _ButtonsTask
from .tasks.cups import PlaceCups, StackCups
from .tasks.drawer_item import PutItemInDrawer
from .tasks.drawers import DRAWERS, _DrawerTask
from .tasks.grill import _GrillTask
from .tasks.jars import ButtonCloseJar, _JarTask
from .tasks.peg import InsertOntoSquarePeg
from .tasks.pour import PourFromCupToCup
from .tasks.slide_block import SlideBlockToColorTarget
from .tasks.wine import PlaceWineAtRackLocation
from .world.cameras import CameraFrame
from .world.world import World

ALL_CAMERAS = ("front", "left_shoulder", "right_shoulder", "wrist")
# The tasks whose reference sub-goals this module knows: the foundation stage's eight, whose
# experts read the scene only at the start, then the rest of the suite (issue 7), whose
# experts read it as they go (towers, nested cups), so that their sub-goals need a run.
STATIC_TASKS = CORE_TASKS
RUN_TASKS = ("close_jar", "light_bulb_in", "put_item_in_drawer", "stack_blocks", "insert_onto_square_peg",
             "stack_cups", "place_cups", "place_wine_at_rack_location", "close_jar_banana",
             "close_jar_distractor", "condition_block", "stack_cups_blocks", "push_buttons_shape",
             "button_close_jar", "pour_from_cup_to_cup")
PLANNED_TASKS = STATIC_TASKS + RUN_TASKS
TABLE_HEIGHT = 0.0  # m: the table top is z = 0 in the base frame (world.py)
_BODY_MASK = 0xFFFFFF


def make_world(image_size: int = 256) -> World:
    """A world with the four cameras the detector fuses."""
    return World(cameras=ALL_CAMERAS, image_size=image_size)


def ground_truth(task: Task) -> tuple[GroundTruthObject, ...]:
    """The task's ObjectInfo list as core data."""
    return tuple(
        GroundTruthObject(o.name, tuple(o.position), tuple(o.extent), o.color, o.rgba, dict(o.attributes))
        for o in task.objects()
    )


def observe(task: Task) -> tuple[Observation, dict[str, CameraFrame]]:
    """Render every camera of the task's world; the observation and the raw frames (with seg)."""
    frames = task.world.render()
    views = tuple(CameraView(n, f.rgb, f.depth, f.K, f.T_base_cam) for n, f in frames.items())
    obs = Observation(views=views, ground_truth=ground_truth(task),
                      joint_positions=task.world.robot.state().joint_positions, table_height=TABLE_HEIGHT)
    return obs, frames


@dataclass(frozen=True, eq=False)
class ReferenceSubGoal:
    """A sub-goal of the expert: position (3,) base frame m, gripper openness before/at,
    the object acted on and the reference object (ground-truth names)."""

    position: np.ndarray
    gripper_before: float
    gripper_at: float
    object: str
    reference: str | None


def _tower(task, base: str, blocks: list[int]) -> list[tuple[str, str | None]]:
    out, below = [], base
    for b in blocks:
        name = task.world.names[b]
        out += [(name, None), (name, below)]
        below = name
    return out


def _objects_acted_on(task: Task) -> list[tuple[str, str | None]]:
    """(object, reference) of each expert sub-goal, from the task's own attributes (read
    before the expert runs: the order follows the scene as it is at the start)."""
    if isinstance(task, PushButtonsShape):
        return [(f"button_{c}", None) for c in task.targets]
    if isinstance(task, _JarTask):
        out = [("lid", None), ("lid", f"jar_{task.target_color}")]
        return out + [(f"button_{task.button_color}", None)] if isinstance(task, ButtonCloseJar) else out
    if isinstance(task, LightBulbIn):
        return [(f"bulb_{task.color}", None), (f"bulb_{task.color}", "lamp")]
    if isinstance(task, PutItemInDrawer):
        handle = f"cabinet/drawer_{task.drawer}/handle"
        return [(handle, None), (handle, None), ("item", None), ("item", handle)]
    if isinstance(task, StackBlocks):
        targets = task.nearest_first([b for b, c in zip(task.blocks, task.colors) if c == task.color], task.zone)
        return _tower(task, "stacking_zone", targets[:task.count])
    if isinstance(task, ConditionBlock):
        base, *rest = task.tower_blocks()
        return _tower(task, task.world.names[base], rest)
    if isinstance(task, InsertOntoSquarePeg):
        return [("ring", None), ("ring", f"spoke_{task.color}")]
    if isinstance(task, PourFromCupToCup):
        return [(f"cup_{task.source}", None), (f"cup_{task.source}", f"cup_{task.target}")]
    if isinstance(task, StackCups):  # and stack_cups_blocks
        return [x for c in task.others_in_order(task.target)
                for x in ((f"cup_{c}", None), (f"cup_{c}", f"cup_{task.target}"))]
    if isinstance(task, PlaceCups):
        return [x for c in task.cups_in_order() for x in ((f"cup_{c}", None), (f"cup_{c}", "cup_holder"))]
    if isinstance(task, PlaceWineAtRackLocation):
        return [("wine_bottle", None), ("wine_bottle", f"wine_rack/{task.slot}")]
    if isinstance(task, _ButtonsTask):
        colors = task.targets if task.name == "push_buttons" else task.targets[:1]
        return [(f"button_{c}", None) for c in colors]
    if isinstance(task, _DrawerTask):
        handle = f"cabinet/drawer_{task.drawer}/handle"
        return [(handle, None), (handle, None)]  # grasp and pull, or push_start and push_shut
    if isinstance(task, _GrillTask):
        return [(task.meat, None), (task.meat, "grill")]
    if isinstance(task, SlideBlockToColorTarget):
        return [("block", f"target_{task.color}")] * 2  # push_start, push_to
    raise TypeError(f"no reference sub-goals for task {task.name}")


def expert_subgoals(task: Task, runner=None, on_tick=lambda: None) -> list[ReferenceSubGoal]:
    """The expert's sub-goals, from its waypoints.

    Stands in for sub-goal keypose discovery on recorded demos (paper Algorithm 4). For the
    foundation stage's tasks (STATIC_TASKS), whose experts read the scene only at the start,
    from the waypoints without running them: a waypoint is a sub-goal when the gripper
    changes there (grasping tasks) or when contact with a new set of objects starts there (a
    straight-line move allowed to touch them); in touch tasks, the waypoint a push starts
    from is one too (`_pushes`; as keyposes.subgoals.contact_starts), with the push's gripper
    before and at it (the fingers must be closed there; close_drawer's close on arrival). The
    other tasks' experts run in the task's
    world with `runner` (an ExpertRunner; ExpertFailed passes through; `on_tick` as in
    ExpertRunner.run), and their sub-goals are where the gripper changes (grasping tasks),
    a closing in free air counting at the contact that follows it (a press), or where a
    contact starts (touch tasks); pouring's is where the cup is tipped. Recovery waypoints
    are skipped.
    """
    if task.name not in STATIC_TASKS:
        return _run_subgoals(task, runner, on_tick)
    out: list[tuple[np.ndarray, float, float]] = []
    gripper, allowed = 1.0, ()
    previous = None
    for wp in task.expert():
        if wp.recovery:
            continue
        g = 1.0 if wp.gripper == "open" else 0.0
        gripper_change = task.kind is TaskKind.GRASPING and g != gripper
        contact = wp.motion == "linear" and bool(wp.allowed) and set(wp.allowed) != set(allowed)
        if task.kind is TaskKind.TOUCH and contact and previous is not None and _pushes(previous, wp):
            out.append((np.asarray(previous.position, dtype=float), g, g))
        if gripper_change or contact:
            out.append((np.asarray(wp.position, dtype=float), gripper, g))
        gripper, allowed, previous = g, wp.allowed, wp
    names = _objects_acted_on(task)
    if len(names) != len(out):
        raise RuntimeError(f"{task.name}: {len(out)} expert sub-goals but {len(names)} objects")
    return [ReferenceSubGoal(pos, before, at, o, r) for (pos, before, at), (o, r) in zip(out, names)]


def _pushes(start: Waypoint, end: Waypoint) -> bool:
    """Whether a move into contact is a push (along the table, or a drawer's normal) rather
    than a press (down onto a button): more horizontal than vertical."""
    d = np.subtract(end.position, start.position)
    return bool(np.linalg.norm(d[:2]) > abs(d[2]))


def _run_subgoals(task: Task, runner, on_tick) -> list[ReferenceSubGoal]:
    if runner is None:
        raise ValueError(f"{task.name}: its expert reads the scene as it goes; its sub-goals need a runner")
    names = _objects_acted_on(task)
    done: list = []

    def recorded():
        for wp in task.expert():
            yield wp
            done.append(wp)  # reached: the runner asks for the next one only after this one

    runner.run_waypoints(task, recorded(), on_tick)
    out: list[tuple[np.ndarray, float, float]] = []
    gripper, allowed, pending, previous = 1.0, (), False, None
    for wp in done:
        if wp.recovery:
            continue
        g = 1.0 if wp.gripper == "open" else 0.0
        pos = np.asarray(wp.position, dtype=float)
        contact = wp.motion == "linear" and bool(wp.allowed) and set(wp.allowed) != set(allowed)
        if task.kind is TaskKind.TOUCH:
            if contact and previous is not None and _pushes(previous, wp):
                out.append((np.asarray(previous.position, dtype=float), g, g))
            if contact:
                out.append((pos, gripper, g))
        elif g != gripper and g == 0.0 and not wp.allowed:
            pending = True  # closing in the air: the press that follows is the sub-goal
        elif g != gripper or (pending and contact):
            out.append((pos, gripper if not pending else 0.0, g))
            pending = False
        elif isinstance(task, PourFromCupToCup) and g == 0.0 and wp.motion == "linear" and not wp.allowed \
                and len(out) == 1:
            out.append((pos, 0.0, 0.0))  # tipped over the target
        gripper, allowed, previous = g, wp.allowed, wp
    if len(names) != len(out):
        raise RuntimeError(f"{task.name}: {len(out)} expert sub-goals but {len(names)} objects")
    return [ReferenceSubGoal(pos, before, at, o, r) for (pos, before, at), (o, r) in zip(out, names)]


HOLD_GAP = 0.002  # m per finger: fingers this far apart or more have something between them


def is_holding(world: World) -> bool:
    """Whether both fingers touch the same body (or link) other than the robot with a gap
    between them (closed fingers pressing on a button touch it with both, holding nothing)."""
    robot, c = world.robot.body_id, world.client
    if float(np.min(world.robot.state().finger_positions)) < HOLD_GAP:
        return False
    touched = [{(pt[2], pt[4]) for pt in p.getContactPoints(bodyA=robot, linkIndexA=link, physicsClientId=c)
                if pt[2] != robot} for link in (9, 10)]
    return bool(touched[0] & touched[1])


def handle_boxes(task: Task) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Ground-truth AABB (lower, upper) of every drawer handle of a drawer task, by name."""
    if not isinstance(task, _DrawerTask):
        return {}
    half = np.array([0.0075, task.size.handle_length / 2, 0.0075])
    return {f"cabinet/drawer_{name}/handle": (task.handle_position(j) - half, task.handle_position(j) + half)
            for j, name in enumerate(DRAWERS)}


def segment_labels(task: Task, frames: dict[str, CameraFrame], segmentation: Segmentation) -> dict[int, str | None]:
    """The ground-truth name of each mark: the body (or link) most of its pixels show, a
    handle when its centre lies within 2 cm of that handle's box; None for the table,
    the robot and marks of several objects; a part of a body that the task lists as an object
    of its own (a spoke of the peg's base) when the mark lies within 2 cm of its box. For
    scoring only."""
    world = task.world
    handles = handle_boxes(task)
    bodies = set(world.names.values())
    parts = {o.name: (np.asarray(o.position) - np.asarray(o.extent) / 2, np.asarray(o.position)
                      + np.asarray(o.extent) / 2) for o in task.objects()
             if o.name not in bodies and o.name.split("/")[0] not in bodies}
    votes: dict[int, Counter] = {m.mark: Counter() for m in segmentation.marks}
    for view_name, labels in segmentation.labels.items():
        seg = frames[view_name].seg
        for mark in votes:
            ids = seg[labels == mark]
            if ids.size:
                votes[mark].update(Counter(zip((ids & _BODY_MASK).tolist(), ((ids >> 24) - 1).tolist())))
    out: dict[int, str | None] = {}
    for m in segmentation.marks:
        bodies = Counter()
        for (body, _), n in votes[m.mark].items():
            bodies[body] += n
        body, n = bodies.most_common(1)[0] if bodies else (None, 0)
        if body is None or n < 0.6 * sum(bodies.values()) or body not in world.names or body == world.robot.body_id:
            out[m.mark] = None
            continue
        name = world.names[body]
        if name == "cabinet":  # the cabinet's drawers are its links
            links = Counter({link: k for (b, link), k in votes[m.mark].items() if b == body})
            link, k = links.most_common(1)[0]
            if link >= 0 and k >= 0.6 * n:
                name = world.link_name(body, link)
        for handle, (lo, hi) in handles.items():
            if handle.startswith(name + "/") and np.all(m.position >= lo - 0.02) and np.all(m.position <= hi + 0.02):
                name = handle
        for part, (lo, hi) in parts.items():
            if np.all(m.lower >= lo - 0.02) and np.all(m.upper <= hi + 0.02):
                name = part
        out[m.mark] = None if name == "table" else name
    return out


PART_MARGIN = 0.02  # m: a derived part is the ground-truth object whose box, grown by this, holds its centre


def context_labels(context: SceneContext, marks: dict[int, str | None], task: Task) -> dict[str, str | None]:
    """Context object name -> ground-truth name, through the marks. An object that shares
    its mark with others (a part the selector derived from one mark: a bulb's holder, a
    rack's slots) is the ground-truth object of its kind whose box holds its centre."""
    shared = Counter(o.mark for o in context.objects)
    truth = task.objects()
    out: dict[str, str | None] = {}
    for o in context.objects:
        name = marks.get(o.mark)
        if shared[o.mark] > 1:
            hits = [t for t in truth if kind_for_name(t.name, dict(t.attributes)) == o.kind
                    and np.all(np.abs(o.position - np.asarray(t.position)) <= np.asarray(t.extent) / 2 + PART_MARGIN)]
            if hits:
                name = min(hits, key=lambda t: float(np.linalg.norm(o.position - np.asarray(t.position)))).name
        out[o.name] = name
    return out
