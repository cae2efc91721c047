"""Button tasks: push_buttons (base) and push_button_light (novel).

A button is a housing with a cap on a prismatic joint along -z, held up by a weak
position controller (the spring); it is pressed when the cap is past half its travel.
"""

from __future__ import annotations

import abc
from collections.abc import Iterator

import numpy as np
import pybullet as p

from ..world.world import World
from .assets import COLOR_NAMES, Articulated, Box, PrismaticLink, articulated_urdf, rgba, urdf_file
from .base import ObjectInfo, Task, TaskKind, Waypoint, top_down

HOUSING_HALF = (0.035, 0.035, 0.012)
CAP_HALF = (0.022, 0.022, 0.008)
CAP_TRAVEL = 0.012  # m
PRESSED_AT = CAP_TRAVEL / 2
SPRING_FORCE = 4.0  # N holding the cap up
# m the expert pushes the cap down: 1 mm short of its travel, so that a press a few mm short
# of the demos' still counts (it was 7 mm, 1 mm past PRESSED_AT, with the fingertip taken as 1 cm)
PRESS_DEPTH = 0.011
FINGERTIP_BELOW_EE = 0.008  # m: closed fingertips reach this far past the grasp target (measured on a cap)
BUTTONS = 3


def button(color: str, scale: float = 1.0) -> Articulated:
    """A button of a colour; `scale` sizes its housing and cap across (not its travel)."""
    housing_half = (HOUSING_HALF[0] * scale, HOUSING_HALF[1] * scale, HOUSING_HALF[2])
    cap_half = (CAP_HALF[0] * scale, CAP_HALF[1] * scale, CAP_HALF[2])
    housing = Box(housing_half, (0, 0, HOUSING_HALF[2]), tuple(0.6 * c for c in rgba(color)[:3]) + (1.0,))
    cap = PrismaticLink(
        name="cap", boxes=(Box(cap_half, (0, 0, CAP_HALF[2]), rgba(color)),),
        origin=(0.0, 0.0, 2 * HOUSING_HALF[2]), axis=(0.0, 0.0, -1.0), lower=0.0, upper=CAP_TRAVEL,
        mass=0.02, damping=0.1, friction=0.0,
    )
    return Articulated(f"button_{color}", (housing,), (cap,))


def add_button(world: World, color: str, xy: np.ndarray, scale: float = 1.0) -> int:
    """A button named button_<color> on the table at xy (m), its cap held up by the spring."""
    body = world.load_urdf(f"button_{color}", urdf_file(articulated_urdf(button(color, scale))), (*xy, 0.0))
    p.setJointMotorControl2(body, 0, p.POSITION_CONTROL, targetPosition=0.0, force=SPRING_FORCE,
                            physicsClientId=world.client)
    return body


def is_pressed(world: World, body: int) -> bool:
    """Whether a button's cap is past half its travel."""
    return p.getJointState(body, 0, physicsClientId=world.client)[0] > PRESSED_AT


def cap_top(world: World, body: int) -> np.ndarray:
    """The centre of a button's cap top (m, base frame), now."""
    lo, hi = world.aabb(body, 0)
    return np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2]])


def press(top: np.ndarray, name: str, previous: tuple[str, ...] = (), yaw: float = 0.0) -> Iterator[Waypoint]:
    """Two waypoints: above the cap (m, base frame), then straight down past the press point,
    fingers closed, the hand turned by yaw (rad). `previous`: a body the move away may still
    touch (the last button pressed)."""
    down = top_down(yaw)
    yield Waypoint(tuple(top + np.array([0, 0, 0.08])), down, "close", "plan", previous)
    pressed = top + np.array([0, 0, FINGERTIP_BELOW_EE - PRESS_DEPTH])
    yield Waypoint(tuple(pressed), down, "close", "linear", (name,))


class _ButtonsTask(Task):
    """Three buttons of distinct colours on the table; presses are recorded as events."""

    kind = TaskKind.TOUCH

    @abc.abstractmethod
    def target_colors(self) -> list[str]:
        """The colours to press, in order (sampled with self.rng where the variation leaves it open)."""

    def build(self) -> None:
        self.targets = self.target_colors()
        others = [c for c in COLOR_NAMES if c not in self.targets and c != "white"]
        extra = [str(c) for c in self.rng.choice(others, BUTTONS - len(self.targets), replace=False)]
        self.colors = self.targets + extra
        positions = self._spread(len(self.colors))
        self.buttons: dict[str, int] = {}
        for color, xy, scale in zip(self.colors, positions, self.scales()):
            self.buttons[color] = add_button(self.world, color, xy, scale)
        self.presses: list[str] = []
        self._down = {c: False for c in self.colors}
        self.world.on_tick(self._watch_presses)

    def scales(self) -> list[float]:
        """The size of each button in self.colors (1 = the standard button)."""
        return [1.0] * len(self.colors)

    def _spread(self, n: int, min_gap: float = 0.13) -> list[np.ndarray]:
        """n positions on the table at least min_gap apart (rejection sampling, seeded)."""
        while True:
            xy = np.column_stack([self.rng.uniform(0.35, 0.58, n), self.rng.uniform(-0.23, 0.23, n)])
            gaps = [np.linalg.norm(a - b) for i, a in enumerate(xy) for b in xy[i + 1:]]
            if min(gaps, default=1.0) >= min_gap:
                return list(xy)

    def _watch_presses(self) -> None:
        for color, body in self.buttons.items():
            down = is_pressed(self.world, body)
            if down and not self._down[color]:
                self.presses.append(color)
            self._down[color] = down

    def cap_top(self, color: str) -> np.ndarray:
        return cap_top(self.world, self.buttons[color])

    def press_in_order(self, colors: list[str]) -> Iterator[Waypoint]:
        """For each button: above its cap, then straight down past the press point.

        Fingers closed; two keyposes a button, as RLBench's push-button waypoints. The move
        to the next button starts touching the last one, which it may therefore touch.
        """
        previous: tuple[str, ...] = ()
        for color in colors:
            yield from press(self.cap_top(color), f"button_{color}", previous)
            previous = (f"button_{color}",)

    def objects(self) -> list[ObjectInfo]:
        return [
            self.object_info(f"button_{c}", color=c, rgba=rgba(c), kind="button")
            for c in self.colors
        ]


class PushButtons(_ButtonsTask):
    """Variation v: the first target colour is colour v % 20; 1, 2 or 3 targets (v // 20)."""

    name = "push_buttons"
    variation_count = 50

    def target_colors(self) -> list[str]:
        first = COLOR_NAMES[self.variation % 20]
        count = self.variation // 20 + 1
        rest = [c for c in COLOR_NAMES if c not in (first, "white")]
        return [first] + [str(c) for c in self.rng.choice(rest, count - 1, replace=False)]

    def instructions(self) -> list[str]:
        first, *rest = self.targets
        return [
            f"push the {first} button" + "".join(f", then the {c} button" for c in rest),
            f"press the {first} button" + "".join(f", then press the {c} button" for c in rest),
            f"push down the {first} button" + "".join(f", then push down the {c} button" for c in rest),
        ]

    def success(self) -> bool:
        """The targets were first pressed in the instructed order."""
        first_presses = list(dict.fromkeys(c for c in self.presses if c in self.targets))
        return first_presses == self.targets

    def expert(self) -> Iterator[Waypoint]:
        yield from self.press_in_order(self.targets)


class PushButtonLight(_ButtonsTask):
    """Novel: press the button of the light's colour, right the first time (3 steps)."""

    name = "push_button_light"
    variation_count = 20
    max_steps = 3

    def target_colors(self) -> list[str]:
        return [COLOR_NAMES[self.variation]]

    def build(self) -> None:
        super().build()
        light = self.targets[0]
        # Off to one side, so that it hides no button from the front camera.
        x, y = self.rng.uniform(0.66, 0.72), self.rng.choice([-1, 1]) * self.rng.uniform(0.24, 0.3)
        self.world.add_box("light_post", (0.01, 0.01, 0.04), (x, y, 0.04), (0.3, 0.3, 0.3, 1.0), mass=0.0)
        self.world.add_box("light", (0.025, 0.025, 0.025), (x, y, 0.105), rgba(light), mass=0.0)

    def instructions(self) -> list[str]:
        return [
            "push the button with the same color as the light",
            "press the button whose color matches the light",
            "push down the button that has the light's color",
        ]

    def success(self) -> bool:
        return bool(self.presses) and self.presses[0] == self.targets[0]

    def expert(self) -> Iterator[Waypoint]:
        yield from self.press_in_order(self.targets[:1])

    def objects(self) -> list[ObjectInfo]:
        light = self.targets[0]
        return super().objects() + [self.object_info("light", color=light, rgba=rgba(light), kind="light")]
