"""push_buttons_shape (additional novel): press the three buttons from the smallest to the largest.

The push_buttons scene with buttons of three sizes; the instruction names no colour, only
the order by size. Variation v: the smallest button has colour v, the others are sampled.
"""

from __future__ import annotations

from .assets import COLOR_NAMES, rgba
from .base import ObjectInfo
from .buttons import BUTTONS, PushButtons

SCALES = (0.7, 1.0, 1.3)  # housing and cap sizes across, smallest first
SIZE_NAMES = ("small", "medium", "large")


class PushButtonsShape(PushButtons):
    name = "push_buttons_shape"
    variation_count = len(COLOR_NAMES)

    def target_colors(self) -> list[str]:
        """All three buttons, smallest first: the order to press them in."""
        first = COLOR_NAMES[self.variation]
        rest = [c for c in COLOR_NAMES if c not in (first, "white")]
        return [first] + [str(c) for c in self.rng.choice(rest, BUTTONS - 1, replace=False)]

    def scales(self) -> list[float]:
        return list(SCALES)

    def instructions(self) -> list[str]:
        return ["press the buttons in order of their size, from smallest to largest",
                "push the buttons from the smallest one to the largest one",
                "press the smallest button first, then the middle-sized one, then the largest"]

    def objects(self) -> list[ObjectInfo]:
        return [self.object_info(f"button_{c}", color=c, rgba=rgba(c), kind="button", size=size)
                for c, size in zip(self.colors, SIZE_NAMES)]
