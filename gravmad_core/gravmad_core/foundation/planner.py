"""The Planner: instruction + scene context -> sub-tasks -> sub-goals (paper Algorithm 5).

`OfflinePlanner` is deterministic and needs no network: the grammar reads the instruction,
the resolver grounds its noun phrases in the context, each command expands into composer
skills (e.g. 'open' = grasp the handle, pull it out), and the composer's skill library
turns each sub-task into a sub-goal. Every failure becomes a refused Plan with the reason;
a refused plan has no sub-goals, so nothing is executed.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .composer import ComposeError, offline_spec, realize
from .context import Plan, SceneContext, SceneObject, SubTask
from .grammar import Command, GrammarError, NounPhrase, parse
from .instruction import InstructionError, check_instruction


class PlanningError(ValueError):
    """The instruction does not fit the scene (unknown, missing or ambiguous objects)."""


class Planner(Protocol):
    """Anything that turns an instruction and a context into a Plan (never raises on bad input)."""

    name: str

    def plan(self, instruction: str, context: SceneContext) -> Plan: ...


def describe(o: SceneObject) -> str:
    """How a sub-task's text names an object: 'red button', 'bottom drawer's handle'."""
    if o.kind == "handle" and "placement" in o.attributes:
        return f"{o.attributes['placement']} drawer's handle"
    if o.kind == "drawer" and "placement" in o.attributes:
        return f"{o.attributes['placement']} drawer"
    return f"{o.color} {o.kind}" if o.color else o.kind


def _listing(objects: list[SceneObject]) -> str:
    return ", ".join(f"{describe(o)} ({o.name})" for o in objects) or "none"


class Resolver:
    """Grounds noun phrases in a scene context."""

    def __init__(self, context: SceneContext) -> None:
        self.ctx = context

    def resolve(self, np_: NounPhrase, previous: list[SceneObject], previous_kind: str | None) -> list[SceneObject]:
        """The objects a noun phrase refers to (PlanningError when none or too many fit)."""
        if np_.pronoun:
            if not previous:
                raise PlanningError(f"{np_.text!r} refers to nothing mentioned before")
            return list(previous)
        kind = previous_kind if np_.kind == "one" else np_.kind
        if kind is None:
            raise PlanningError(f"{np_.text!r} does not say what kind of object")
        if kind == "table":
            raise PlanningError("the table is not an object to act on")
        everything = self.ctx.of_kind(kind)
        if kind == "drawer" and not everything:
            everything = self.ctx.of_kind("handle")  # a detected scene knows drawers by their handles
        candidates = list(everything)
        if not everything:
            raise PlanningError(f"there is no {kind} in the scene (objects: {_listing(list(self.ctx.objects))})")
        for attr, values in (("color", np_.colors), ("placement", np_.placements)):
            if len(set(values)) > 1:
                raise PlanningError(f"contradictory: {np_.text!r} cannot be both {' and '.join(sorted(set(values)))}")
            if values:
                candidates = [o for o in candidates if self._attr(o, attr) == values[0]]
        if np_.same_color_as is not None:
            ref = self.one(np_.same_color_as, previous, kind)
            if ref.color is None:
                raise PlanningError(f"the colour of the {describe(ref)} is unknown")
            candidates = [o for o in candidates if o.color == ref.color and o is not ref]
        if np_.most_common_color:
            counts = Counter(o.color for o in candidates if o.color)
            if not counts:
                raise PlanningError(f"no {kind} has a known colour")
            top = counts.most_common()
            if len(top) > 1 and top[0][1] == top[1][1]:
                tied = sorted(c for c, n in top if n == top[0][1])
                raise PlanningError(f"no single most common colour among the {kind}s: {', '.join(tied)} tie")
            candidates = [o for o in candidates if o.color == top[0][0]]
        if len(set(np_.sizes)) > 1:
            raise PlanningError(f"contradictory: {np_.text!r} cannot be both small and large")
        if np_.sizes and len(candidates) > 1:
            pick = min if np_.sizes[0] == "small" else max
            candidates = [pick(candidates, key=lambda o: o.volume)]
        if len(set(np_.sides)) > 1:
            raise PlanningError(f"contradictory: {np_.text!r} cannot be both left and right")
        if np_.sides and len(candidates) > 1:
            # the robot's left is +y in the base frame
            pick = max if np_.sides[0] == "left" else min
            candidates = [pick(candidates, key=lambda o: o.position[1])]
        if np_.closer_to is not None and len(candidates) > 1:
            ref = self.one(np_.closer_to, previous, kind)
            candidates = [min((o for o in candidates if o is not ref),
                              key=lambda o: float(np.linalg.norm(o.position - ref.position)))]
        if not candidates:
            if np_.optional:
                return []
            raise PlanningError(f"no {np_.text!r} in the scene; {kind}s there: {_listing(everything)}")
        if np_.count == 0:
            return candidates
        if np_.indefinite:
            return candidates[:1]
        want = np_.count or 1
        if len(candidates) != want:
            what = "too few" if len(candidates) < want else "ambiguous"
            raise PlanningError(f"{what}: {len(candidates)} objects match {np_.text!r} ({_listing(candidates)}), "
                                f"{want} wanted")
        return candidates

    def one(self, np_: NounPhrase, previous: list[SceneObject], previous_kind: str | None) -> SceneObject:
        found = self.resolve(np_, previous, previous_kind)
        if len(found) != 1:
            raise PlanningError(f"{np_.text!r} must name one object, found {len(found)}")
        return found[0]

    @staticmethod
    def _attr(o: SceneObject, attr: str) -> str | None:
        return o.color if attr == "color" else o.attributes.get(attr)

    def handle_of(self, drawer: SceneObject) -> SceneObject:
        """The handle of a drawer (or the handle itself)."""
        if drawer.kind == "handle":
            return drawer
        placement = drawer.attributes.get("placement")
        handles = [h for h in self.ctx.of_kind("handle")
                   if h.name.startswith(drawer.name + "/") or (placement and h.attributes.get("placement") == placement)]
        if not handles:
            raise PlanningError(f"no handle of the {describe(drawer)} in the scene")
        return handles[0]


@dataclass
class _Step:
    task: SubTask
    implied: bool = False  # added by an expansion ('take X off Y' implies setting X down)


class OfflinePlanner:
    """The deterministic grammar planner with the offline composer's skill library."""

    name = "offline"

    def subtasks(self, instruction: str, context: SceneContext) -> tuple[list[SubTask], list[str]]:
        """Sub-tasks of a checked instruction and notes (skipped optional objects)."""
        resolver = Resolver(context)
        steps: list[_Step] = []
        notes: list[str] = []
        previous: list[SceneObject] = []
        previous_kind: str | None = None
        held: SceneObject | None = None
        support: dict[str, SceneObject] = {}  # object name -> what it was taken from
        for cmd in parse(instruction):
            objects = resolver.resolve(cmd.object, previous, previous_kind)
            if not objects:
                notes.append(f"skipped {cmd.text!r}: no {cmd.object.text!r} in the scene")
                continue
            if cmd.source is not None:
                src = resolver.one(cmd.source, previous, previous_kind)
                for o in objects:
                    support[o.name] = src
            dest = None
            if cmd.destination is not None:
                dest = resolver.one(cmd.destination, objects, objects[0].kind)
            for o in objects:
                for action, obj, ref, implied in self._expand(cmd, o, dest, held, support, resolver):
                    steps.append(_Step(SubTask(action, obj.name, ref.name if ref else None,
                                               _text(action, obj, ref)), implied))
                    # an implied set-down may be replaced by a later clause: the object stays held
                    if action == "grasp":
                        held = obj
                    elif (action.startswith("place") and not implied) or action == "pull_open":
                        held = None
            previous = objects
            previous_kind = objects[0].kind if cmd.object.kind != "one" else previous_kind
        return _tidy(steps), notes

    def _expand(self, cmd: Command, o: SceneObject, dest: SceneObject | None, held: SceneObject | None,
                support: dict[str, SceneObject], resolver: Resolver
                ) -> list[tuple[str, SceneObject, SceneObject | None, bool]]:
        """(action, object, reference, implied) steps of one command on one object."""
        verb, parts = cmd.verb, set(cmd.particles)
        drawer_like = o.kind in ("drawer", "handle")
        opening = bool(parts & {"open", "out"})
        closing = bool(parts & {"shut", "closed", "in"})
        if opening and closing:
            raise PlanningError(f"contradictory: {cmd.text!r} says both open and shut")
        if verb in ("press", "push") and o.kind in ("button", "light") and dest is None:
            if verb == "push" and (opening or closing):
                raise PlanningError(f"cannot {cmd.text!r}: buttons are pressed")
            return [("press", o, None, False)]
        if drawer_like and verb in ("open", "close", "push", "pull", "slide") and dest is None:
            wants_open = verb == "open" or (verb in ("pull", "slide") and opening) or (verb == "pull" and not closing)
            wants_close = verb == "close" or (verb in ("push", "slide") and closing) or (verb == "push" and not opening)
            if (verb == "open" and closing) or (verb == "close" and opening) or (wants_open and wants_close):
                raise PlanningError(f"contradictory: {cmd.text!r} says both open and shut")
            handle = resolver.handle_of(o)
            if wants_open:
                return [("grasp", handle, None, False), ("pull_open", handle, None, False)]
            if wants_close:
                return [("push_shut", handle, None, False)]
            raise PlanningError(f"{cmd.text!r}: say whether the drawer should be opened or shut")
        if verb == "grasp" and dest is None:
            return [("grasp", resolver.handle_of(o) if drawer_like else o, None, False)]
        if verb == "take" and dest is None:
            steps = [("grasp", o, None, False)]
            if o.name in support:
                steps.append(("place_beside", o, support[o.name], True))
            return steps
        if verb in ("place", "stack", "take", "move", "grasp") or (verb in ("slide", "push", "cover") and dest):
            if cmd.relation is None:
                raise PlanningError(f"{cmd.text!r}: where to? (say on, in, to or beside what)")
            if verb in ("slide", "push", "cover") or (verb == "move" and dest is not None and dest.kind == "target"):
                if dest is None:
                    raise PlanningError(f"{cmd.text!r}: slide it to what?")
                return [("push_to", o, dest, False)]
            steps = [] if held is o else [("grasp", o, None, False)]
            if cmd.relation == "beside":
                ref = dest or support.get(o.name)
                if ref is None:
                    raise PlanningError(f"{cmd.text!r}: beside what? (nothing it was taken from)")
                return steps + [("place_beside", o, ref, False)]
            if dest.kind == "handle" and cmd.relation == "in":
                raise PlanningError(f"{cmd.text!r}: this scene knows the drawer only by its handle; cannot put "
                                    "anything in it")
            if dest is o:
                raise PlanningError(f"contradictory: {cmd.text!r} puts an object on itself")
            return steps + [("place_in" if cmd.relation == "in" else "place_on", o, dest, False)]
        raise PlanningError(f"unsupported: cannot {cmd.verb_word} a {o.kind} ({cmd.text!r})")

    def plan(self, instruction: str, context: SceneContext) -> Plan:
        try:
            text = check_instruction(instruction)
            subtasks, notes = self.subtasks(text, context)
            goals = tuple(realize(offline_spec(t, context), t, context) for t in subtasks)
        except (InstructionError, GrammarError, PlanningError, ComposeError) as e:
            return Plan.refused(instruction if isinstance(instruction, str) else repr(instruction), self.name, str(e))
        if not subtasks:
            notes.append("nothing to do")
        return Plan(instruction=text, subtasks=tuple(subtasks), subgoals=goals, backend=self.name,
                    warnings=tuple(notes))


def _text(action: str, o: SceneObject, ref: SceneObject | None) -> str:
    r = describe(ref) if ref is not None else ""
    return {
        "press": f"press the {describe(o)}",
        "grasp": f"grasp the {describe(o)}",
        "place_on": f"put the {describe(o)} on the {r}",
        "place_in": f"put the {describe(o)} in the {r}",
        "place_beside": f"set the {describe(o)} down beside the {r}",
        "pull_open": f"pull the {o.attributes.get('placement', '')} drawer open".replace("  ", " "),
        "push_shut": f"push the {o.attributes.get('placement', '')} drawer shut".replace("  ", " "),
        "push_to": f"push the {describe(o)} onto the {r}",
    }[action]


def _tidy(steps: list[_Step]) -> list[SubTask]:
    """Drop an implied set-down that a later explicit placement of the same object replaces,
    and repeated sub-tasks ('grip the handle and pull the drawer open' grasps once)."""
    keep: list[_Step] = []
    for i, s in enumerate(steps):
        if s.implied and s.task.action.startswith("place"):
            later = steps[i + 1:]
            replaced = next((t for t in later if t.task.object == s.task.object
                             and (t.task.action == "grasp" or t.task.action.startswith("place"))), None)
            if replaced is not None and replaced.task.action != "grasp":
                continue
        if keep and keep[-1].task == s.task:
            continue
        keep.append(s)
    return [s.task for s in keep]
