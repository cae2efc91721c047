"""Jar tasks: close_jar (base); close_jar_banana, close_jar_distractor (novel); button_close_jar
(additional novel).

Two jars stand on the table and one lid lies beside them. Closing a jar means putting the
lid on it and screwing it down: the lid has to sit on the jar and be turned clockwise (seen
from above) by the wrist while it sits there, which a ScrewMonitor measures from the lid's
pose. A lid dropped onto the jar without the turn does not close it.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as p

from .assets import COLOR_NAMES, ScrewMonitor, add_cylinder, rgba, scatter
from .base import LayoutError, ObjectInfo, Task, TaskKind, Waypoint, top_down
from .buttons import add_button, cap_top, is_pressed, press

JAR_RADIUS = 0.028
JAR_HEIGHT = 0.09
LID_RADIUS = 0.031  # m: 6.2 cm across, inside the open gripper's 7.2 cm
LID_HALF_HEIGHT = 0.0125
LID_RGBA = (0.6, 0.6, 0.62, 1.0)
GRASP_BELOW_TOP = 0.01  # m below the lid's top face at which the fingers close
SEAT_CLEARANCE = 0.003  # m above the jar at which the expert holds the lid while turning it
SCREW_TURN = np.pi / 2  # rad the expert turns the lid
SCREW_NEEDED = 1.0  # rad of turn that closes the jar
# The fingers hold a round lid equally well at any yaw: start a quarter turn anticlockwise so
# that the clockwise turn stays within top_down's yaw range (no wrist flip half way).
GRASP_YAW = np.pi / 4
LIFT = 0.12  # m
BLOCK_HALF = 0.022
TALL_GAP = 0.15  # m between the jars, the lid and the other items
LAYOUTS = 50  # jar layouts tried before a scene counts as impossible
BANANA_HALF = (0.05, 0.014, 0.014)
BANANA_RGBA = (0.95, 0.85, 0.2, 1.0)


class _JarTask(Task):
    """Two jars of distinct colours (static) and a lid; variation v: the target jar's colour."""

    kind = TaskKind.GRASPING
    variation_count = len(COLOR_NAMES)
    extra_items = 0  # distractors or props that subclasses place on the table

    def build(self) -> None:
        self.colors = self.jar_colors()
        self.jar_xy, lid = self.layout()
        for color, xy in self.jar_xy.items():
            add_cylinder(self.world, f"jar_{color}", JAR_RADIUS, JAR_HEIGHT, (*xy, JAR_HEIGHT / 2), rgba(color))
        self.lid = add_cylinder(self.world, "lid", LID_RADIUS, 2 * LID_HALF_HEIGHT, (*lid, LID_HALF_HEIGHT),
                                LID_RGBA, mass=0.03, friction=1.2)
        # Screwing needs the lid on the target jar, so only that seat is watched.
        self.screw = ScrewMonitor(self.world, self.lid, self.jar_xy[self.target_color],
                                  JAR_HEIGHT + LID_HALF_HEIGHT, radius=0.008, height_tolerance=0.006)

    def jar_colors(self) -> list[str]:
        """The two jars' colours, the target's first."""
        target = COLOR_NAMES[self.variation]
        return [target, str(self.rng.choice([c for c in COLOR_NAMES if c != target]))]

    def layout(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Jar positions by colour and the lid's position (m, base frame); spare spots for
        subclasses' items go to self.extra_xy."""
        # The open hand spans 21 cm along the finger axis and its palm passes below a jar's
        # top while it grasps the lid: TALL_GAP keeps jars out of its way at any yaw.
        for _ in range(LAYOUTS):
            spots = scatter(self.rng, 3, TALL_GAP)
            try:
                # Some jar layouts leave no room for the items (close_jar_distractor v14 seed
                # 1000, which looped for ever before scatter gave up): lay the jars out again.
                self.extra_xy = scatter(self.rng, self.extra_items, 0.13, avoid=spots, avoid_gap=TALL_GAP)
            except LayoutError:
                continue
            return dict(zip(self.colors, spots[:2])), spots[2]
        raise LayoutError(f"no room for {self.extra_items} items {TALL_GAP} m clear of the jars and lid "
                          f"in {LAYOUTS} jar layouts")

    @property
    def target_color(self) -> str:
        """The colour of the jar to close."""
        return self.colors[0]

    def instructions(self) -> list[str]:
        c = self.target_color
        return [f"close the {c} jar", f"screw on the {c} jar lid", f"grasping the lid, lift it from the table "
                f"and use it to seal the {c} jar", f"pick up the lid from the table and put it on the {c} jar"]

    def jar_closed(self) -> bool:
        """The lid sits on the target jar and has been screwed down (paper: no release needed)."""
        return self.screw.seated() and self.screw.turned >= SCREW_NEEDED

    def success(self) -> bool:
        return self.jar_closed()

    def close_jar(self) -> Iterator[Waypoint]:
        """Grasp the lid from above, lift, carry over the jar, lower, turn it and let go: six keyposes."""
        lid = np.asarray(p.getBasePositionAndOrientation(self.lid, physicsClientId=self.world.client)[0])
        grasp = top_down(GRASP_YAW)
        grasp_z = lid[2] + LID_HALF_HEIGHT - GRASP_BELOW_TOP
        low = ("lid", "table")  # the fingertips pass a few mm above the table
        yield Waypoint((lid[0], lid[1], grasp_z + 0.1), grasp, "open")
        yield Waypoint((lid[0], lid[1], grasp_z), grasp, "close", "linear", low)
        yield Waypoint((lid[0], lid[1], grasp_z + LIFT), grasp, "close", "linear", low)
        jar = self.jar_xy[self.target_color]
        seated_z = JAR_HEIGHT + 2 * LID_HALF_HEIGHT - GRASP_BELOW_TOP + SEAT_CLEARANCE
        on_jar = (f"jar_{self.target_color}",)
        yield Waypoint((jar[0], jar[1], seated_z + 0.08), grasp, "close")
        yield Waypoint((jar[0], jar[1], seated_z), grasp, "close", "linear", on_jar)
        yield Waypoint((jar[0], jar[1], seated_z), top_down(GRASP_YAW - SCREW_TURN), "open", "linear", on_jar)

    def expert(self) -> Iterator[Waypoint]:
        yield from self.close_jar()

    def objects(self) -> list[ObjectInfo]:
        return [self.object_info(f"jar_{c}", color=c, rgba=rgba(c), kind="jar") for c in self.colors] + [
            self.object_info("lid", color="silver", rgba=LID_RGBA, kind="lid")
        ]


class CloseJar(_JarTask):
    name = "close_jar"


class CloseJarDistractor(_JarTask):
    """Novel: a button and a block, both seen in training, stand near the jars (20 colours)."""

    name = "close_jar_distractor"
    extra_items = 2

    def build(self) -> None:
        super().build()
        spare = [c for c in COLOR_NAMES if c not in self.colors and c != "white"]
        self.distractor_colors = [str(c) for c in self.rng.choice(spare, 2, replace=False)]
        button_xy, block_xy = self.extra_xy
        add_button(self.world, self.distractor_colors[0], button_xy)
        self.world.add_box("block", (BLOCK_HALF,) * 3, (*block_xy, BLOCK_HALF), rgba(self.distractor_colors[1]))

    def objects(self) -> list[ObjectInfo]:
        button, block = self.distractor_colors
        return super().objects() + [
            self.object_info(f"button_{button}", color=button, rgba=rgba(button), kind="button"),
            self.object_info("block", color=block, rgba=rgba(block), kind="block"),
        ]


class CloseJarBanana(_JarTask):
    """Novel: close the jar closer to the banana. Variation 0: the jar on the robot's left
    (+y), 1: the one on its right; both jars' colours are sampled."""

    name = "close_jar_banana"
    variation_count = 2

    def jar_colors(self) -> list[str]:
        return [str(c) for c in self.rng.choice(COLOR_NAMES, 2, replace=False)]

    def layout(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        for _ in range(LAYOUTS):
            *jars, lid = scatter(self.rng, 3, TALL_GAP)
            jars.sort(key=lambda xy: -xy[1])  # the left jar (+y) first
            target, other = jars[self.variation], jars[1 - self.variation]
            # The banana lies beside the target on the side away from the other jar.
            away = (target - other) / np.linalg.norm(target - other)
            turn = self.rng.uniform(-0.6, 0.6)
            away = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]]) @ away
            self.banana_xy = target + 0.09 * away
            if np.linalg.norm(self.banana_xy - lid) > 0.12 and abs(self.banana_xy[1]) < 0.3:
                return {self.colors[0]: target, self.colors[1]: other}, lid
        raise LayoutError(f"no room for the banana beside the target jar in {LAYOUTS} jar layouts")

    def build(self) -> None:
        super().build()
        # Lying across the line from the jar, as if dropped beside it.
        out = self.banana_xy - self.jar_xy[self.target_color]
        yaw = float(np.arctan2(out[1], out[0])) + np.pi / 2
        orn = (0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2))
        self.world.add_box("banana", BANANA_HALF, (*self.banana_xy, BANANA_HALF[2]), BANANA_RGBA, orientation=orn)

    def instructions(self) -> list[str]:
        return ["close the jar closer to the banana", "screw the lid onto the jar next to the banana",
                "put the lid on the jar that is nearest to the banana"]

    def objects(self) -> list[ObjectInfo]:
        return super().objects() + [self.object_info("banana", color="yellow", rgba=BANANA_RGBA, kind="banana")]


class ButtonCloseJar(_JarTask):
    """Additional novel: close the jar, then push the button; success needs that order."""

    name = "button_close_jar"
    extra_items = 1

    def build(self) -> None:
        super().build()
        spare = [c for c in COLOR_NAMES if c not in self.colors and c != "white"]
        self.button_color = str(self.rng.choice(spare))
        self.button = add_button(self.world, self.button_color, self.extra_xy[0])
        self.pressed_after_closing = False
        self.world.on_tick(self._watch_button)

    def _watch_button(self) -> None:
        # The monitor sees the screw state of this tick: it was registered first.
        if is_pressed(self.world, self.button) and self.jar_closed():
            self.pressed_after_closing = True

    def instructions(self) -> list[str]:
        c = self.target_color
        return [f"after close the {c} jar, push the button", f"close the {c} jar, then press the button",
                f"screw the lid onto the {c} jar and then push the button"]

    def success(self) -> bool:
        return self.jar_closed() and self.pressed_after_closing

    def expert(self) -> Iterator[Waypoint]:
        *closing, turn = self.close_jar()
        yield from closing
        yield turn
        # Straight up first: a sideways move would sweep the open fingers through the lid.
        up = (turn.position[0], turn.position[1], turn.position[2] + 0.06)
        yield Waypoint(up, turn.orientation, "open", "linear", turn.allowed + ("lid",))
        top = cap_top(self.world, self.button)
        # The hand's narrow side towards the nearest jar: its palm passes below the jars' tops.
        jar = min(self.jar_xy.values(), key=lambda xy: float(np.linalg.norm(xy - top[:2])))
        to_jar = jar - top[:2]
        yield from press(top, f"button_{self.button_color}", yaw=float(np.arctan2(to_jar[1], to_jar[0])))

    def objects(self) -> list[ObjectInfo]:
        c = self.button_color
        return super().objects() + [self.object_info(f"button_{c}", color=c, rgba=rgba(c), kind="button")]
