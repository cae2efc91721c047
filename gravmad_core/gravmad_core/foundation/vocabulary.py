"""The scene vocabulary: colour names and the nouns the planner and the detectors know.

The colour set is RLBench's (the task suite's variations use it). Each noun has its
synonyms, an optional category ('meat') and, for the som detector, what it looks like:
footprint and height ranges, shape cues and, for objects of a fixed colour, a prototype
colour. That table stands in for an open-vocabulary recogniser (no CLIP or SAM weights
can be had here); a real scene gets its own entries.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# name -> rgb in 0..1 (RLBench's colour set).
COLORS: dict[str, tuple[float, float, float]] = {
    "red": (1.0, 0.0, 0.0),
    "maroon": (0.5, 0.0, 0.0),
    "lime": (0.0, 1.0, 0.0),
    "green": (0.0, 0.5, 0.0),
    "blue": (0.0, 0.0, 1.0),
    "navy": (0.0, 0.0, 0.5),
    "yellow": (1.0, 1.0, 0.0),
    "cyan": (0.0, 1.0, 1.0),
    "magenta": (1.0, 0.0, 1.0),
    "silver": (0.75, 0.75, 0.75),
    "gray": (0.5, 0.5, 0.5),
    "orange": (1.0, 0.5, 0.0),
    "olive": (0.5, 0.5, 0.0),
    "purple": (0.5, 0.0, 0.5),
    "teal": (0.0, 0.5, 0.5),
    "azure": (0.0, 0.5, 1.0),
    "violet": (0.5, 0.0, 1.0),
    "rose": (1.0, 0.0, 0.5),
    "black": (0.0, 0.0, 0.0),
    "white": (1.0, 1.0, 1.0),
}
COLOR_SYNONYMS: dict[str, str] = {"grey": "gray", "pink": "rose", "burgundy": "maroon", "scarlet": "red",
                                   "aqua": "cyan", "fuchsia": "magenta", "gold": "yellow", "golden": "yellow",
                                   "lilac": "violet", "lavender": "violet"}
# Two-word colour names -> RLBench's name (each unambiguous within COLORS).
COLOR_PHRASES: dict[tuple[str, str], str] = {
    ("dark", "red"): "maroon", ("dark", "blue"): "navy", ("navy", "blue"): "navy", ("light", "blue"): "azure",
    ("sky", "blue"): "azure", ("light", "green"): "lime", ("bright", "green"): "lime", ("dark", "green"): "green",
    ("light", "grey"): "silver", ("light", "gray"): "silver", ("dark", "grey"): "gray", ("dark", "gray"): "gray",
}


def color_word(word: str) -> str | None:
    """The colour name a word denotes, or None."""
    word = COLOR_SYNONYMS.get(word, word)
    return word if word in COLORS else None


def word_forms(word: str) -> list[str]:
    """The word and the stems its inflections may come from ('cubes' -> 'cube', 'pressing'
    -> 'press', 'sliding' -> 'slide', 'putting' -> 'put', 'boxes' -> 'box'), in that order."""
    forms = [word]
    for suffix in ("ing", "ed", "es", "s"):
        if word.endswith(suffix) and len(word) > len(suffix) + 2:
            stem = word[:-len(suffix)]
            forms += [stem, stem + "e"]
            if len(stem) > 2 and stem[-1] == stem[-2]:
                forms.append(stem[:-1])  # 'putting', 'dropped'
            if suffix == "es" and stem.endswith("i"):
                forms.append(stem[:-1] + "y")
    return forms


def nearest_color(rgb: np.ndarray) -> tuple[str, float]:
    """The colour name nearest to rgb (3,) in 0..1, and its distance (Euclidean in RGB)."""
    names = list(COLORS)
    d = np.linalg.norm(np.array([COLORS[n] for n in names]) - np.asarray(rgb, float), axis=1)
    i = int(np.argmin(d))
    return names[i], float(d[i])


@dataclass(frozen=True)
class Noun:
    """A kind of object: its words, its category and how the som detector recognises it.

    footprint: (min, max) of the larger horizontal size, m; width: (min, max) of the
    smaller one, m; height: (min, max) z size, m;
    elevated: its bottom is above the table (True), on it (False) or either (None);
    elongated: its footprint is at least 1.8:1 (True), within 1.5:1 (False) or either;
    prototype: rgb 0..1 of an object of fixed appearance (its albedo as the som detector
    measures it), None when any colour goes;
    stacked_parts: marks standing on its top within its footprint are parts of it (a lamp's
    body and its socket differ in colour);
    base: the kind of the wider base of its own colour it stands in (a bulb in its holder):
    the mark's part below where it narrows;
    divided_into: the kind of the three compartments along its long axis (a rack's slots, a
                  cup holder's wells) when it is at least selector.MIN_DIVIDED_LENGTH long,
    named left/middle/right by y (the robot's left is +y).
    """

    kind: str
    words: tuple[str, ...]
    category: str | None = None
    footprint: tuple[float, float] = (0.0, 10.0)
    width: tuple[float, float] = (0.0, 10.0)
    height: tuple[float, float] = (0.0, 10.0)
    elevated: bool | None = None
    elongated: bool | None = None
    prototype: tuple[float, float, float] | None = None
    stacked_parts: bool = False
    base: str | None = None
    divided_into: str | None = None
    recognised: bool = True  # whether the som selector may label a mark with it
    movable: bool = True  # whether the robot may pick it up or push it (a grill, a rack, a target: no)


NOUNS: tuple[Noun, ...] = (
    # 4 cm tall (housing and cap), up to 10 cm across (push_buttons_shape's large one)
    Noun("button", ("button", "buttons", "switch"), movable=False, footprint=(0.04, 0.12), height=(0.032, 0.06), elevated=False,
         elongated=False),
    Noun("light", ("light", "lights", "indicator"), movable=False, footprint=(0.03, 0.08), height=(0.03, 0.08), elevated=True,
         elongated=False),
    Noun("handle", ("handle", "handles", "knob", "pull"), movable=False, footprint=(0.04, 0.16), width=(0.01, 0.06), height=(0.008, 0.035),
         elevated=True, elongated=True),
    Noun("drawer", ("drawer", "drawers"), recognised=False, movable=False),
    Noun("cabinet", ("cabinet", "chest", "dresser", "cupboard"), movable=False, footprint=(0.2, 0.8), width=(0.15, 0.8), height=(0.2, 0.8)),
    # 3 to 5 cm cubes; lower than a cup (7 cm) of the same footprint
    Noun("block", ("block", "cube", "blocks", "cubes", "item", "items", "object", "brick"), footprint=(0.025, 0.08),
         height=(0.02, 0.06), elevated=None, elongated=False),
    Noun("target", ("target", "square", "plane", "targets", "squares", "spot", "patch", "pad", "tile", "marker", "area", "mat"), movable=False, footprint=(0.06, 0.16),
         height=(0.0, 0.008), elevated=False, elongated=False),
    Noun("grill", ("grill", "barbecue", "bbq", "griddle", "grille"), movable=False, footprint=(0.15, 0.5), height=(0.05, 0.2), elevated=False,
         prototype=(0.15, 0.15, 0.15)),
    Noun("chicken", ("chicken", "drumstick"), category="meat", footprint=(0.04, 0.12), height=(0.01, 0.06),
         prototype=(0.93, 0.78, 0.52)),
    Noun("steak", ("steak", "beef"), category="meat", footprint=(0.04, 0.14), height=(0.01, 0.05),
         prototype=(0.55, 0.12, 0.1)),
    Noun("meat", ("meat",), recognised=False),
    # The rest of the task suite (issue 7): jars and lids, bulbs, cups, pegs, wine racks.
    # 9 cm tall: taller than a cup (7 cm) of its size
    Noun("jar", ("jar", "jars", "pot"), footprint=(0.04, 0.08), height=(0.08, 0.12), elevated=False, elongated=False),
    # 2.5 cm tall: lower than a button (4 cm) of its size and grey
    Noun("lid", ("lid", "lids", "cap"), footprint=(0.04, 0.08), height=(0.01, 0.032), elevated=None,
         elongated=False, prototype=(0.6, 0.6, 0.62)),
    # with the holder it stands in (same colour, merged by the segmenter): 8 cm tall
    Noun("bulb", ("bulb", "bulbs", "lightbulb"), footprint=(0.02, 0.06), height=(0.04, 0.1), elongated=False, base="holder"),
    Noun("holder", ("holder", "holders", "stand"), movable=False, footprint=(0.04, 0.35), height=(0.01, 0.04), elevated=False,
         divided_into="well"),
    Noun("well", ("well", "wells"), recognised=False, movable=False),
    # its body alone (6 cm); the socket on it is a part of another colour
    Noun("lamp", ("lamp", "socket", "fixture"), movable=False, footprint=(0.07, 0.14), height=(0.04, 0.12), elevated=False,
         elongated=False, stacked_parts=True),
    Noun("cup", ("cup", "cups", "mug", "mugs", "glass", "tumbler"), footprint=(0.04, 0.1), height=(0.06, 0.08), elevated=False,
         elongated=False),
    Noun("ring", ("ring", "rings", "hoop", "loop", "washer"), footprint=(0.05, 0.2), height=(0.01, 0.04), elevated=False),
    # the spokes stand on a 1 cm base: not on the table, not far above it
    Noun("spoke", ("spoke", "spokes", "peg", "pegs", "pin", "post", "rod", "pole"), movable=False, footprint=(0.008, 0.03), height=(0.04, 0.1),
         elongated=False),
    Noun("bottle", ("bottle", "bottles", "wine"), footprint=(0.04, 0.09), height=(0.15, 0.3), elevated=False,
         elongated=False),
    Noun("rack", ("rack", "racks"), movable=False, footprint=(0.2, 0.4), height=(0.04, 0.12), elevated=False, divided_into="slot"),
    Noun("slot", ("slot", "slots", "compartment", "position", "bay"), recognised=False, movable=False),
    Noun("zone", ("zone",), movable=False, footprint=(0.08, 0.12), height=(0.0, 0.005), elevated=False, elongated=False,
         prototype=(0.2, 0.2, 0.2)),
    Noun("banana", ("banana", "bananas"), footprint=(0.08, 0.14), height=(0.015, 0.04), elevated=False,
         elongated=True, prototype=(0.95, 0.85, 0.2)),
    Noun("liquid", ("liquid", "water", "contents", "drink"), recognised=False),
    Noun("tower", ("tower", "stack", "pile", "column"), recognised=False, movable=False),
    Noun("table", ("table", "side", "counter"), recognised=False, movable=False),
)
_BY_WORD = {w: n for n in NOUNS for w in n.words}
_BY_KIND = {n.kind: n for n in NOUNS}


def noun_for_word(word: str) -> Noun | None:
    """The noun a word (or an inflection of one: 'mugs', 'lightbulbs') names, or None."""
    for form in word_forms(word):
        if form in _BY_WORD:
            return _BY_WORD[form]
    return None


def noun(kind: str) -> Noun:
    return _BY_KIND[kind]


def kind_for_name(name: str, attributes: dict[str, str]) -> str:
    """The vocabulary kind of a ground-truth object named like 'button_red', 'cup_holder' or
    'cabinet/drawer_bottom/handle': the last path part's last known word (the head noun),
    else its 'kind' attribute, else the name itself."""
    for word in reversed(name.split("/")[-1].split("_")):
        n = _BY_WORD.get(word)
        if n is not None:
            return n.kind
    kind = attributes.get("kind")
    if kind and kind in _BY_KIND:
        return kind
    for word in reversed((kind or "").split("_")):  # 'rack_slot', 'bulb_holder'
        n = _BY_WORD.get(word)
        if n is not None:
            return n.kind
    return kind or name


KNOWN_NOUN_WORDS: tuple[str, ...] = tuple(sorted(_BY_WORD))
