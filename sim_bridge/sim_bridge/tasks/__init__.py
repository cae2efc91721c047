"""The GravMAD task suite rebuilt in PyBullet (paper Appendix B): names, variations, success."""

from __future__ import annotations

from ..world.world import World
from .base import LayoutError, ObjectInfo, Task, TaskKind, Waypoint
from .blocks import ConditionBlock, StackBlocks
from .bulb import LightBulbIn
from .button_shapes import PushButtonsShape
from .buttons import PushButtonLight, PushButtons
from .cups import PlaceCups, StackCups, StackCupsBlocks
from .drawer_item import PutItemInDrawer
from .drawers import CloseDrawer, OpenDrawer, OpenDrawerSmall
from .grill import MeatOffGrill, MeatOnGrill
from .jars import ButtonCloseJar, CloseJar, CloseJarBanana, CloseJarDistractor
from .peg import InsertOntoSquarePeg
from .pour import PourFromCupToCup
from .slide_block import SlideBlockToColorTarget
from .wine import PlaceWineAtRackLocation

# The paper's task groups: trained on (Table 1), generalization (Table 2), the appendix's extra novel tasks.
_GROUPS: dict[str, tuple[type[Task], ...]] = {
    "base": (OpenDrawer, SlideBlockToColorTarget, PushButtons, MeatOffGrill, CloseJar, LightBulbIn, PutItemInDrawer,
             StackBlocks, InsertOntoSquarePeg, StackCups, PlaceCups, PlaceWineAtRackLocation),
    "novel": (CloseDrawer, OpenDrawerSmall, PushButtonLight, MeatOnGrill, CloseJarBanana, CloseJarDistractor,
              ConditionBlock, StackCupsBlocks),
    "additional": (PushButtonsShape, ButtonCloseJar, PourFromCupToCup),
}
TASK_GROUPS: dict[str, tuple[str, ...]] = {g: tuple(t.name for t in ts) for g, ts in _GROUPS.items()}
TASKS: dict[str, type[Task]] = {t.name: t for ts in _GROUPS.values() for t in ts}

# The paper's first four base tasks and their four novel counterparts: the set the foundation,
# the policy and the node graph were built and measured on.
CORE_TASKS = ("open_drawer", "slide_block_to_color_target", "push_buttons", "meat_off_grill",
              "close_drawer", "open_drawer_small", "push_button_light", "meat_on_grill")


class UnknownTaskError(KeyError):
    def __str__(self) -> str:
        return f"unknown task {self.args[0]!r}; known tasks: {', '.join(sorted(TASKS))}"


def task_class(name: str) -> type[Task]:
    try:
        return TASKS[name]
    except KeyError:
        raise UnknownTaskError(name) from None


def expand_tasks(names: list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """Task names, with group names (TASK_GROUPS: base, novel, additional) replaced by their
    tasks, in order, without repeats."""
    out: list[str] = []
    for name in names:
        for t in TASK_GROUPS.get(name, (name,)):
            task_class(t)
            if t not in out:
                out.append(t)
    return tuple(out)


def make_task(name: str, world: World, variation: int, seed: int) -> Task:
    """Build task `name` (variation, seed) in `world` (which is reset first)."""
    return task_class(name)(world, variation, seed)


__all__ = ["CORE_TASKS", "TASKS", "TASK_GROUPS", "LayoutError", "ObjectInfo", "Task", "TaskKind", "UnknownTaskError",
           "Waypoint", "expand_tasks", "make_task", "task_class"]
