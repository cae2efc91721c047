"""The Planner: instruction + scene context -> sub-tasks -> sub-goals (paper Algorithm 5).

`OfflinePlanner` is deterministic and needs no network: the grammar reads the instruction,
the resolver grounds its noun phrases in the context, each command expands into composer
skills (e.g. 'open' = grasp the handle, pull it out), and the composer's skill library
turns each sub-task into a sub-goal. Every failure becomes a refused Plan with the reason;
a refused plan has no sub-goals, so nothing is executed.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from gravmad_core.geometry.workspace import TABLE_MIDDLE_XY

from .composer import CLOSED_OPENING, ComposeError, drawer_moved, drawer_state, offline_spec, placed_object, realize
from .context import Plan, SceneContext, SceneObject, SubTask
from .grammar import Command, GrammarError, NounPhrase, parse
from .instruction import InstructionError, check_instruction
from .vocabulary import noun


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
        self.noted: NounPhrase | None = None  # what a 'find the most common colour of X' clause named

    def resolve(self, np_: NounPhrase, previous: list[SceneObject], previous_kind: str | None) -> list[SceneObject]:
        """The objects a noun phrase refers to (PlanningError when none or too many fit)."""
        if np_.pronoun:
            if not previous:
                raise PlanningError(f"{np_.text!r} refers to nothing mentioned before")
            return list(previous)
        kind = previous_kind if np_.kind == "one" else np_.kind
        if kind == "table":
            raise PlanningError("the table is not an object to act on")
        # 'the navy one' with nothing named before: whatever in the scene fits the words
        everything = self.ctx.of_kind(kind) if kind is not None else list(self.ctx.objects)
        if kind is None and not (np_.colors or np_.placements or np_.sizes or np_.sides or np_.same_color_as):
            raise PlanningError(f"{np_.text!r} does not say what kind of object")
        kind = kind or "object"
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
        if np_.state == "open":
            candidates = [o for o in candidates if self._is_open(o)]
        if np_.resting_on is not None:
            support = self.one(np_.resting_on, previous, kind)
            candidates = [o for o in candidates if o is not support and _rests_on(o, support)]
        if np_.rank is not None and len(candidates) > 1:
            candidates = [self._ranked(candidates, *np_.rank)]
        if np_.kind == "one" and len(candidates) > 1:
            # 'the middle one' with nothing named before: a part goes with its whole (a drawer, not its handle)
            candidates = [o for o in candidates if not any(o.name.startswith(w.name + "/") for w in candidates)]
        if kind in ("drawer", "handle") and len(candidates) > 1 and previous and not np_.placements \
                and previous[0].kind in ("drawer", "handle") and "placement" in previous[0].attributes:
            # 'grab the middle handle and pull the drawer open': that handle's drawer
            candidates = [o for o in candidates if o.attributes.get("placement") == previous[0].attributes["placement"]]
        if np_.same_color_as is not None:
            color = self.color_of(np_.same_color_as, previous, kind)
            candidates = [o for o in candidates if o.color == color and o.kind != "noted_color"]
            if np_.same_color_as.kind not in ("noted_color",) and not np_.same_color_as.most_common_color:
                ref = self.one(np_.same_color_as, previous, kind)
                candidates = [o for o in candidates if o is not ref]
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
            by_volume = sorted(candidates, key=lambda o: o.volume)
            if np_.size_rank >= len(by_volume) or (np_.size_rank and np_.sizes[0] == "medium"):
                raise PlanningError(f"{np_.text!r}: there are only {len(by_volume)} {kind}s")
            at = {"small": np_.size_rank, "medium": len(by_volume) // 2, "large": -1 - np_.size_rank}[np_.sizes[0]]
            candidates = [by_volume[at]]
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

    @staticmethod
    def _ranked(candidates: list[SceneObject], end: str, k: int) -> SceneObject:
        """The k-th (1 = first) of the candidates counted from an end: top/bottom by their
        placement or height, left/right by y (the robot's left is +y)."""
        order = {"top": 0, "middle": 1, "bottom": 2}
        if end in ("top", "bottom"):
            if all(o.attributes.get("placement") in order for o in candidates):
                ranked = sorted(candidates, key=lambda o: order[o.attributes["placement"]])
            else:
                ranked = sorted(candidates, key=lambda o: -o.position[2])
            ranked = ranked if end == "top" else ranked[::-1]
        else:
            ranked = sorted(candidates, key=lambda o: -o.position[1] if end == "left" else o.position[1])
        if k > len(ranked):
            raise PlanningError(f"there are only {len(ranked)} of them, no number {k} from the {end}")
        return ranked[k - 1]

    def color_of(self, np_: NounPhrase, previous: list[SceneObject], previous_kind: str | None) -> str:
        """The colour a phrase names: one object's, the most common of several ('the most
        common colour among the blocks'), or the one a 'find' clause named ('that colour')."""
        if np_.kind == "noted_color":
            if self.noted is None:
                raise PlanningError("'that color' refers to no colour found before")
            np_ = self.noted
        if np_.most_common_color:
            found = self.resolve(dataclasses.replace(np_, most_common_color=False, count=0), previous, previous_kind)
            counts = Counter(o.color for o in found if o.color).most_common()
            if not counts:
                raise PlanningError(f"no {np_.kind} has a known colour")
            if len(counts) > 1 and counts[0][1] == counts[1][1]:
                tied = sorted(c for c, n in counts if n == counts[0][1])
                raise PlanningError(f"no single most common colour among the {np_.kind}s: {', '.join(tied)} tie")
            return counts[0][0]
        ref = self.one(np_, previous, previous_kind)
        if ref.color is None:
            raise PlanningError(f"the colour of the {describe(ref)} is unknown")
        return ref.color

    def one(self, np_: NounPhrase, previous: list[SceneObject], previous_kind: str | None) -> SceneObject:
        found = self.resolve(np_, previous, previous_kind)
        if len(found) != 1:
            raise PlanningError(f"{np_.text!r} must name one object, found {len(found)}")
        return found[0]

    def _is_open(self, o: SceneObject) -> bool:
        """Whether a drawer (or its handle) is out (composer.drawer_state)."""
        if o.kind not in ("drawer", "handle"):
            return False
        try:
            return drawer_state(self.handle_of(o), self.ctx)[1] >= CLOSED_OPENING
        except (PlanningError, ComposeError):
            return False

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
        state = _PlanState()
        commands = parse(instruction)
        for k, cmd in enumerate(commands):
            if cmd.verb == "ignore":
                continue
            if cmd.verb == "note":
                if cmd.object.pronoun:
                    # 'look at the blocks, find their most common colour'
                    if resolver.noted is None:
                        raise PlanningError(f"{cmd.text!r}: whose colour?")
                    cmd.object = dataclasses.replace(resolver.noted, most_common_color=True, count=0)
                resolver.noted = cmd.object
                continue
            if cmd.verb in ("look", "find"):
                # 'look at the light': its colour is 'that colour'; 'find the button ...': 'it' next
                if cmd.verb == "look":
                    resolver.noted = cmd.object
                found = resolver.resolve(cmd.object, previous, previous_kind)
                if cmd.verb == "find" or len(found) == 1:
                    previous, previous_kind = found, found[0].kind if found else previous_kind
                continue
            after = commands[k + 1] if k + 1 < len(commands) else None
            objects, dest = self._ground(cmd, after, resolver, previous, previous_kind, state)
            if cmd.verb in ("grasp", "take") and len(objects) > 1 and after is not None and after.object.pronoun \
                    and after.destination is not None:
                previous, previous_kind = objects, objects[0].kind  # 'pick up 3 cups and place them ...':
                continue  # one at a time, by the placing
            if not objects:
                notes.append(f"skipped {cmd.text!r}: no {cmd.object.text!r} in the scene")
                continue
            if cmd.source is not None and cmd.source.kind != "table" and cmd.object.kind != "liquid":
                src = self._source(cmd, resolver, previous, previous_kind)
                for o in objects:
                    support[o.name] = src
            for o in objects:
                expansion = self._expand(cmd, o, dest, held, support, resolver, state)
                if expansion and expansion[0][3] and held is not None and expansion[0][1] is not held \
                        and steps and steps[-1].task == SubTask("grasp", held.name, None, _text("grasp", held, None)):
                    steps.pop()  # 'pick up the block and put it in the drawer': open the drawer first
                for action, obj, ref, implied in expansion:
                    check_subtask(action, obj, ref)
                    steps.append(_Step(SubTask(action, obj.name, ref.name if ref else None,
                                               _text(action, obj, ref)), implied))
                    # an implied set-down may be replaced by a later clause: the object stays held
                    if action == "grasp":
                        held = obj
                    elif (action.startswith("place") and not implied) or action == "pull_open":
                        held = None
                    if action == "pull_open":
                        state.opened.add(obj.name)
                    if action.startswith("place") and ref is not None:
                        state.placed[obj.name] = ref.name
                        state.tower_top = obj
            previous = objects
            previous_kind = objects[0].kind if cmd.object.kind != "one" else previous_kind
        subtasks = _tidy(steps)
        check_pushes(subtasks)
        return subtasks, notes

    def _ground(self, cmd: Command, after: Command | None, resolver: Resolver, previous: list[SceneObject],
                previous_kind: str | None, state: _PlanState) -> tuple[list[SceneObject], SceneObject | None]:
        """The objects a command acts on, in order, and its destination (if any)."""
        np_ = cmd.object
        if np_.kind == "liquid":
            if cmd.source is None:
                raise PlanningError(f"{cmd.text!r}: pour from what?")
            np_ = cmd.source  # 'pour the contents of the red cup ...': the cup
        owner = None
        if np_.kind == "lid" and np_.owner_kind == "jar":
            # 'screw on the red jar lid': the colour is the jar's
            owner = dataclasses.replace(np_, kind="jar", owner_kind=None)
            np_ = NounPhrase(text="the lid", kind="lid")
        dest_np = cmd.destination if cmd.destination is not None else owner
        if dest_np is not None and dest_np.kind == "table":
            # 'arrange the blocks in a stack on the table'; 'take the steak off the grill and put it
            # on the table': down beside what it was taken from (the expansion's 'beside')
            dest_np = None
        if dest_np is None and cmd.verb_word == "add" and state.tower_top is not None:
            dest_np = NounPhrase(text="the tower", kind="tower")
        # How many of the candidates: 'stack two of the four red blocks', 'place one cup ...'
        want = np_.count
        selecting = want not in (None, 0) and (cmd.stack or cmd.verb == "stack" or dest_np is not None
                                               or (after is not None and after.destination is not None
                                                   and after.object.pronoun))
        if selecting:
            np_ = dataclasses.replace(np_, count=0)
        if cmd.source is not None and cmd.source.kind not in ("table",) and cmd.object.kind != "liquid" \
                and np_.count is None:
            # 'the light bulb from the red holder': the one on it
            src = self._source(cmd, resolver, previous, previous_kind)
            found = resolver.resolve(dataclasses.replace(np_, count=0), previous, previous_kind)
            on = [o for o in found if _rests_on(o, src)]
            if len(on) != 1:
                what = "ambiguous" if on else "none"
                raise PlanningError(f"{what}: {len(on)} objects match {np_.text!r} on the {describe(src)} "
                                    f"({_listing(on or found)})")
            objects = on
        else:
            objects = resolver.resolve(np_, previous, previous_kind)
            if cmd.source is not None and cmd.source.kind == "table":
                lifted = [o for o in objects if o.lower[2] - resolver.ctx.table_height > ON_TABLE]
                if lifted:
                    raise PlanningError(f"the {describe(lifted[0])} is not on the table")
        dest = None
        if dest_np is not None:
            if dest_np.kind == "tower":
                if state.tower_top is None:
                    raise PlanningError(f"{cmd.text!r}: there is no tower to put it on")
                dest = state.tower_top
            elif dest_np.other and not dest_np.pronoun:
                # 'pour the red cup into the other cup': the one that is not the object
                others = [o for o in resolver.resolve(dataclasses.replace(dest_np, count=0, other=False), objects,
                                                      objects[0].kind if objects else None) if o not in objects]
                if len(others) != 1:
                    raise PlanningError(f"{dest_np.text!r} must name one object, found {len(others)}")
                dest = others[0]
            else:
                # a pronoun destination is what the clause before named ('place the block inside of it')
                try:
                    dest = resolver.one(dest_np, previous if dest_np.pronoun else objects,
                                        objects[0].kind if objects else None)
                except PlanningError:
                    if dest_np.kind != "one" or not (dest_np.colors or dest_np.sizes or dest_np.placements):
                        raise
                    # 'push the block to the blue one': the one thing of that colour that is not the block
                    fits = [o for o in resolver.resolve(dataclasses.replace(dest_np, count=0), objects, None)
                            if o not in objects]
                    if len(fits) != 1:
                        raise
                    dest = fits[0]
        if np_.other or (dest is not None and len(objects) > 1):
            objects = [o for o in objects if o is not dest]  # 'the other cups'
        if np_.by_size:
            objects = sorted(objects, key=lambda o: o.volume, reverse=np_.by_size == "descending")
        tower = cmd.stack or cmd.verb == "stack"
        if tower and dest is None and state.tower_top is not None:
            pass  # 'stack two red blocks, then the black block': onto the tower as it grows
        elif tower and dest is None:
            zones = resolver.ctx.of_kind("zone")
            if zones:
                dest = zones[0]
                objects = _nearest_first(objects, dest.position[:2])
            else:
                # no stacking zone: the tower grows on the block nearest the table's middle
                objects = _nearest_first(objects, np.asarray(TABLE_MIDDLE_XY))
        elif selecting and (len(objects) > want or not np_.other):
            anchor = dest if dest is not None else (
                resolver.one(after.destination, objects, objects[0].kind) if after is not None else None)
            if anchor is not None:
                objects = _nearest_first(objects, anchor.position[:2])
        elif dest is not None and len(objects) > 1 and not np_.by_size:
            objects = _nearest_first(objects, dest.position[:2])  # 'the other cups': nearest first
        if selecting:
            if len(objects) < want:
                raise PlanningError(f"too few: {len(objects)} objects match {cmd.object.text!r}, {want} wanted")
            objects = objects[:want]
        if tower and dest is None and objects and state.tower_top is None:
            state.tower_top = objects[0]  # the base stays where it is
            objects = objects[1:]
        return objects, dest

    @staticmethod
    def _source(cmd: Command, resolver: Resolver, previous: list[SceneObject], previous_kind: str | None
                ) -> SceneObject:
        """What a command takes its object from ('off the grill'); where the words fit several
        ('from the holder', 'from its holder'), the one of them that the object rests on."""
        try:
            return resolver.one(cmd.source, previous, previous_kind)
        except PlanningError:
            supports = resolver.resolve(dataclasses.replace(cmd.source, count=0), previous, previous_kind)
            found = resolver.resolve(dataclasses.replace(cmd.object, count=0), previous, previous_kind)
            pairs = [(o, s) for o in found for s in supports if _rests_on(o, s)]
            if len(found) != 1 or len(pairs) != 1:
                raise
            return pairs[0][1]

    def _expand(self, cmd: Command, o: SceneObject, dest: SceneObject | None, held: SceneObject | None,
                support: dict[str, SceneObject], resolver: Resolver, state: _PlanState | None = None
                ) -> list[tuple[str, SceneObject, SceneObject | None, bool]]:
        """(action, object, reference, implied) steps of one command on one object."""
        state = state or _PlanState()
        if cmd.destination is not None and cmd.destination.kind == "table" and not (cmd.stack or cmd.verb == "stack"):
            cmd = dataclasses.replace(cmd, relation="beside")
        verb, parts = cmd.verb, set(cmd.particles)
        tower = cmd.stack or verb == "stack"
        if tower and (dest is None or dest.kind == "zone") and state.tower_top is not None:
            dest = state.tower_top  # onto the tower as it grows
        grasp = [] if held is o else [("grasp", o, None, False)]
        if o.kind == "jar" and verb in ("close", "screw"):
            # 'close the red jar': its lid onto it
            lids = resolver.ctx.of_kind("lid")
            if not lids:
                raise PlanningError(f"{cmd.text!r}: there is no lid in the scene")
            lid = min(lids, key=lambda x: float(np.linalg.norm(x.position[:2] - o.position[:2])))
            return ([] if held is lid else [("grasp", lid, None, False)]) + [("place_on", lid, o, False)]
        if verb == "screw":
            if dest is None:
                if state.placed.get(o.name):
                    return []  # 'put the bulb into the lamp and screw it in': done by the placing
                homes = resolver.ctx.of_kind("lamp" if o.kind == "bulb" else "jar")
                if len(homes) != 1:
                    raise PlanningError(f"{cmd.text!r}: screw it into what?")
                dest = homes[0]
            if state.placed.get(o.name) == dest.name:
                return []
            return grasp + [("place_in" if o.kind == "bulb" else "place_on", o, dest, False)]
        if verb == "pour" or (cmd.object.kind == "liquid" and dest is not None):
            # 'transfer the liquid from the red cup to the blue cup': a pour
            if dest is None:
                raise PlanningError(f"{cmd.text!r}: pour it into what?")
            if dest.kind not in CONTAINERS or o.kind not in CONTAINERS:
                raise PlanningError(f"{cmd.text!r}: only a {' or '.join(CONTAINERS)} holds liquid to pour")
            return grasp + [("pour", o, dest, False)]
        # a detected scene knows a drawer by its handle: 'in the bottom drawer' is still a drawer
        named = cmd.destination.kind if cmd.destination is not None else None
        into_drawer = dest is not None and (dest.kind == "drawer" or (dest.kind == "handle" and named == "drawer"))
        if into_drawer and cmd.relation == "in":
            handle = resolver.handle_of(dest)
            opening = [] if handle.name in state.opened else [("grasp", handle, None, True),
                                                              ("pull_open", handle, None, True)]
            state.opened.add(handle.name)
            if opening and held is o:
                grasp = [("grasp", o, None, False)]  # the hand lets it go for the drawer, then takes it again
            return opening + grasp + [("place_in", o, handle, False)]
        if tower and dest is not None:
            return grasp + [("place_in" if o.kind == dest.kind == "cup" else "place_on", o, dest, False)]
        drawer_like = o.kind in ("drawer", "handle")
        opening = bool(parts & {"open", "out"})
        closing = bool(parts & {"shut", "closed", "in"})
        if opening and closing:
            raise PlanningError(f"contradictory: {cmd.text!r} says both open and shut")
        if verb in ("press", "push") and o.kind in ("button", "light") and dest is None:
            if verb == "push" and (opening or closing):
                raise PlanningError(f"cannot {cmd.text!r}: buttons are pressed")
            return [("press", o, None, False)]
        if drawer_like and (verb in ("open", "close", "push", "pull", "slide") or opening or closing) and dest is None:
            # 'get the drawer open': the particle says it whatever the verb
            wants_open = verb == "open" or opening or (verb == "pull" and not closing)
            wants_close = verb == "close" or closing or (verb == "push" and not opening)
            if (verb == "open" and closing) or (verb == "close" and opening) or (wants_open and wants_close):
                raise PlanningError(f"contradictory: {cmd.text!r} says both open and shut")
            handle = resolver.handle_of(o)
            if wants_open:
                return [("grasp", handle, None, False), ("pull_open", handle, None, False)]
            if wants_close:
                return [("push_start", handle, None, False), ("push_shut", handle, None, False)]
            raise PlanningError(f"{cmd.text!r}: say whether the drawer should be opened or shut")
        if verb == "grasp" and dest is None and cmd.source is None:
            return [("grasp", resolver.handle_of(o) if drawer_like else o, None, False)]
        if verb in ("take", "grasp", "move") and dest is None and (verb != "move" or cmd.source is not None) \
                and cmd.relation is None:
            # 'lift the steak off the grill': taken off, it is set down beside what it was on
            steps = [("grasp", o, None, False)]
            if o.name in support:
                steps.append(("place_beside", o, support[o.name], True))
            return steps
        if verb in ("place", "stack", "take", "move", "grasp") or (verb in ("slide", "push", "cover") and dest):
            if cmd.relation is None and cmd.verb_word == "add" and dest is not None:
                cmd = dataclasses.replace(cmd, relation="on")  # 'add a black block': to the tower
            if cmd.relation is None and verb == "place" and o.name in support and held is o:
                # 'take the steak off the grill and put it down': down beside what it was taken from
                return [("place_beside", o, support[o.name], False)]
            if cmd.relation is None:
                raise PlanningError(f"{cmd.text!r}: where to? (say on, in, to or beside what)")
            if (verb in ("slide", "push", "cover") and (dest is None or dest.kind == "target")) \
                    or (verb == "move" and dest is not None and dest.kind == "target"):
                if dest is None:
                    raise PlanningError(f"{cmd.text!r}: slide it to what?")
                return [("push_start", o, dest, False), ("push_to", o, dest, False)]
            steps = [] if held is o else [("grasp", o, None, False)]
            if dest is o and cmd.destination is not None and cmd.destination.pronoun and o.name in support:
                dest = support[o.name]  # 'lift the steak off the grill and set it down next to it': the grill
            if cmd.relation == "beside":
                ref = dest or support.get(o.name)
                if ref is None:
                    raise PlanningError(f"{cmd.text!r}: beside what? (nothing it was taken from)")
                return steps + [("place_beside", o, ref, False)]
            if dest.kind == "handle" and cmd.relation == "in" and dest.name not in state.opened:
                raise PlanningError(f"{cmd.text!r}: this scene knows the drawer only by its handle; cannot put "
                                    "anything in it")
            if dest is o:
                raise PlanningError(f"contradictory: {cmd.text!r} puts an object on itself")
            if SEATS.get(dest.kind) == o.kind:
                raise PlanningError(f"{cmd.text!r} is the wrong way round: a {dest.kind} goes onto a {o.kind}")
            return steps + [("place_in" if cmd.relation == "in" else "place_on", o, dest, False)]
        raise PlanningError(f"unsupported: cannot {cmd.verb_word} a {o.kind} ({cmd.text!r})")

    def plan(self, instruction: str, context: SceneContext) -> Plan:
        try:
            text = check_instruction(instruction)
            subtasks, notes = self.subtasks(text, context)
            goals = _realize_in_order(subtasks, context)
        except (InstructionError, GrammarError, PlanningError, ComposeError) as e:
            return Plan.refused(instruction if isinstance(instruction, str) else repr(instruction), self.name, str(e))
        if not subtasks:
            if any(w.startswith("skipped") for w in notes):
                notes.append("nothing to do")
            else:
                return Plan.refused(text, self.name, "nothing to do: the instruction asks for no action on the scene")
        return Plan(instruction=text, subtasks=tuple(subtasks), subgoals=goals, backend=self.name,
                    warnings=tuple(notes))


@dataclass
class _PlanState:
    """What the plan has done so far: drawers opened, where objects were put, the tower's top."""

    opened: set[str] = dataclasses.field(default_factory=set)
    placed: dict[str, str] = dataclasses.field(default_factory=dict)
    tower_top: SceneObject | None = None


CONTAINERS = ("cup", "jar")  # what holds liquid: what is poured from and into
SEATS = {"lid": "jar", "bulb": "lamp", "ring": "spoke", "bottle": "rack"}  # what goes onto / into what

ON_TABLE = 0.02  # m: an object whose bottom is this close to the table top stands on it
SUPPORT_MARGIN = 0.01  # m: an object rests on a support when its centre is over the support's footprint grown by this


def _rests_on(o: SceneObject, support: SceneObject) -> bool:
    """Whether o is a part of the support ('cabinet/drawer_top/handle' of 'cabinet/drawer_top')
    or stands over its footprint, above its bottom (a steak on the grill, a bulb in its holder)."""
    if o.name.startswith(support.name + "/"):
        return True
    inside = np.all(np.abs(o.position[:2] - support.position[:2]) <= support.extent[:2] / 2 + SUPPORT_MARGIN)
    return bool(inside and o.position[2] > support.lower[2])


def check_subtask(action: str, o: SceneObject, ref: SceneObject | None) -> None:
    """What no plan may hold, whichever backend wrote it (PlanningError): a fixed object
    carried or pushed, a placing the wrong way round (a jar onto its lid), a pour from or
    into what holds no liquid, an object put onto itself."""
    _check_movable(action, o)
    if ref is not None and action.startswith("place") and action != "place_beside":
        if ref.name == o.name:
            raise PlanningError(f"contradictory: the {describe(o)} cannot go onto itself")
        if SEATS.get(ref.kind) == o.kind:
            raise PlanningError(f"the wrong way round: a {ref.kind} goes onto a {o.kind}, not a {o.kind} onto a {ref.kind}")
    if action == "pour" and (ref is None or o.kind not in CONTAINERS or ref.kind not in CONTAINERS or ref.name == o.name):
        raise PlanningError(f"only a {' or '.join(CONTAINERS)} holds liquid to pour, into another one")


PUSHES = ("push_to", "push_shut")  # each starts at a push_start of the same object and reference


def check_pushes(subtasks: Sequence[SubTask]) -> None:
    """What no plan may hold, whichever backend wrote it (PlanningError): a push that does not
    come right after its push_start (the same object and reference), or a push_start that no
    push follows. The push_start is the spot behind the object the push needs; a plan
    without it leads the policy straight to the push's end."""
    for i, t in enumerate(subtasks):
        before = subtasks[i - 1] if i else None
        after = subtasks[i + 1] if i + 1 < len(subtasks) else None
        if t.action in PUSHES and not (before is not None and before.action == "push_start"
                                       and (before.object, before.reference) == (t.object, t.reference)):
            raise PlanningError(f"{t.text!r} ({t.action}) must come right after a push_start of the same object "
                                "and reference")
        if t.action == "push_start" and not (after is not None and after.action in PUSHES
                                             and (after.object, after.reference) == (t.object, t.reference)):
            raise PlanningError(f"{t.text!r} (push_start) must be followed right away by its push_to or push_shut")


def _check_movable(action: str, o: SceneObject) -> None:
    """Refuse to pick up, carry or push a fixed object (a grill, a rack, a target, a spoke)."""
    if action not in ("grasp", "place_on", "place_in", "place_beside", "push_to", "pour") or \
            (action == "grasp" and o.kind == "handle"):
        return
    try:
        movable = noun(o.kind).movable
    except KeyError:
        movable = True  # a kind the vocabulary does not know: the scene's word for it
    if not movable:
        raise PlanningError(f"the {describe(o)} is fixed in place: it cannot be picked up or moved")


def _nearest_first(objects: list[SceneObject], xy: np.ndarray) -> list[SceneObject]:
    return sorted(objects, key=lambda o: float(np.linalg.norm(o.position[:2] - xy)))


def _wells(ctx: SceneContext, support: SceneObject) -> list[SceneObject]:
    """The wells of a support (those whose centre lies over its footprint) in the order they
    are filled: nearest the support's centre first, then the robot's right (-y) first. The
    order is the support's own, not the placed object's: as the support or the object moves,
    the chosen well moves with the support instead of switching to another one."""
    centre = (support.lower[:2] + support.upper[:2]) / 2
    wells = [w for w in ctx.of_kind("well")
             if np.all(w.position[:2] >= support.lower[:2]) and np.all(w.position[:2] <= support.upper[:2])]
    # Distances rounded to the millimetre: the row's two end wells are level, and
    # floating-point noise must not pick between them.
    return sorted(wells, key=lambda w: (round(float(np.linalg.norm(w.position[:2] - centre)), 3), float(w.position[1])))


def _realize_in_order(subtasks: list[SubTask], context: SceneContext) -> tuple:
    """Sub-goals in plan order, each against the scene as the earlier ones leave it: a placed
    object is where it was put, and a placing onto something that has objects stacked on it
    goes onto the top of that stack; onto a support with wells (a cup holder), into its first
    free well in the support's order (the sub-goal still names what the instruction named)."""
    ctx, on_top, goals = context, {}, []
    for i, t in enumerate(subtasks):
        anchor = t.reference
        if t.action.startswith("place") and anchor is not None:
            free = [w for w in _wells(ctx, ctx.get(anchor)) if w.name not in on_top]
            if free:
                anchor = free[0].name
        while anchor in on_top:
            anchor = on_top[anchor]
        task = t if anchor == t.reference else dataclasses.replace(t, reference=anchor)
        goal = realize(offline_spec(task, ctx, subtasks[i + 1:]), task, ctx)
        goals.append(dataclasses.replace(goal, reference=t.reference))
        if t.action in ("pull_open", "push_shut"):
            ctx = drawer_moved(ctx, ctx.get(t.object), t.action, goal.position)
        if t.action.startswith("place") and t.reference is not None:
            moved = placed_object(ctx.get(t.object), ctx.get(anchor), goal.position, t.action)
            ctx = dataclasses.replace(ctx, objects=tuple(moved if o.name == t.object else o for o in ctx.objects))
            if t.action != "place_beside":
                on_top[anchor] = t.object
    return tuple(goals)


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
        "push_start": f"get behind the {describe(o)} to push it onto the {r}" if ref is not None
        else f"get in front of the {describe(o)} to push it",
        "pour": f"pour from the {describe(o)} into the {r}",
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
