"""Set-of-Mark selectors: which marks does the instruction need, and what are they?

`OfflineSelector` names marks by the scene vocabulary (size, shape, height above the
table, colour; vocabulary.py) and keeps those of the kinds the instruction mentions (and
the kinds they imply: a drawer needs its handles and the cabinet). The VLM selector
(llm_backend.py) asks a vision-language model the same question with the marked image.
Both return a SceneContext; positions come from the marks, never from the model.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping

import numpy as np

from .context import SceneContext, SceneObject
from .som import Mark, Segmentation
from .vocabulary import NOUNS, Noun, noun, noun_for_word

ELEVATED = 0.02  # m: a mark whose bottom is this far above the table does not stand on it
ON_TABLE = 0.01  # m: ... and one whose bottom is within this stands on it
PROTOTYPE_DISTANCE = 0.2  # rgb distance (0..1) within which a mark has a noun's fixed colour
HANDLE_BAR_DEPTH = 0.015  # m: the outermost slice of a handle mark taken as its bar
ELONGATED = 1.8  # length : width of an elongated footprint (a handle with its posts: ~2-3)
SQUARE = 1.5  # ... and the most of a roughly square one

IMPLIED: dict[str, tuple[str, ...]] = {
    "drawer": ("handle", "cabinet"),
    "handle": ("cabinet",),
    "meat": ("chicken", "steak"),
}


def relevant_kinds(instruction: str) -> set[str]:
    """The recognisable kinds an instruction mentions, with the kinds they imply."""
    kinds: set[str] = set()
    for word in re.findall(r"[a-z]+", instruction.lower()):
        n = noun_for_word(word)
        if n is not None:
            kinds |= {n.kind, *IMPLIED.get(n.kind, ())}
    return {k for k in kinds if noun(k).recognised}


def fits(n: Noun, m: Mark, table_height: float) -> bool:
    """Whether a mark looks like a noun: size, shape, height above the table, colour."""
    bottom = float(m.lower[2]) - table_height
    ok = (n.footprint[0] <= m.length <= n.footprint[1] and n.width[0] <= m.width <= n.width[1]
          and n.height[0] <= m.extent[2] <= n.height[1])
    if n.elevated is True:
        ok &= bottom > ELEVATED
    elif n.elevated is False:
        ok &= bottom < ON_TABLE
    if n.elongated is True:
        ok &= m.length >= ELONGATED * max(m.width, 1e-3)
    elif n.elongated is False:
        ok &= m.length <= SQUARE * max(m.width, 1e-3)
    if n.prototype is not None:
        ok &= float(np.linalg.norm(m.rgb - np.asarray(n.prototype))) <= PROTOTYPE_DISTANCE
    return bool(ok)


def classify(m: Mark, kinds: Iterable[str], table_height: float) -> str | None:
    """The kind of a mark among `kinds`: a fixed-appearance noun that fits first (nearest
    colour), else the first fitting noun in vocabulary order; None when none fits."""
    candidates = [n for n in NOUNS if n.kind in set(kinds) and n.recognised and fits(n, m, table_height)]
    if not candidates:
        return None
    typed = [n for n in candidates if n.prototype is not None]
    if typed:
        return min(typed, key=lambda n: float(np.linalg.norm(m.rgb - np.asarray(n.prototype)))).kind
    return candidates[0].kind


def build_context(segmentation: Segmentation, kinds_by_mark: Mapping[int, str], source: str) -> SceneContext:
    """The scene context of labelled marks: names, colours, handles' drawers and bars."""
    table = segmentation.table_height
    chosen = {m.mark: m for m in segmentation.marks if m.mark in kinds_by_mark}
    cabinets = [chosen[k] for k, kind in kinds_by_mark.items() if kind == "cabinet"]
    # fragments of the same cabinet (plinth, top edge) are not cabinets of their own
    cabinet = max(cabinets, key=lambda m: len(m.points)) if cabinets else None
    handles = sorted((chosen[k] for k, kind in kinds_by_mark.items() if kind == "handle"),
                     key=lambda m: float(m.position[2]))
    placement = _placements(handles, cabinet)
    objects = []
    for number in sorted(chosen):
        m, kind = chosen[number], kinds_by_mark[number]
        if kind == "cabinet" and m is not cabinet:
            continue
        n = noun(kind)
        attributes = {"category": n.category} if n.category else {}
        position, axis = m.position.copy(), None
        if kind == "handle":
            position, axis = _handle_bar(m, cabinet), m.axis.copy()
            if number in placement:
                attributes["placement"] = placement[number]
        objects.append(SceneObject(
            name=f"{kind}_{number}", mark=number, kind=kind, position=position, extent=m.extent.copy(),
            color=None if n.prototype is not None else m.color, attributes=attributes, axis=axis,
        ))
    return SceneContext(tuple(objects), table_height=table, source=source)


def _placements(handles: list[Mark], cabinet: Mark | None) -> dict[int, str]:
    """bottom/middle/top of each handle: by the third of the cabinet's height it sits in,
    or by rank when three handles and no cabinet are seen."""
    names = ("bottom", "middle", "top")
    if cabinet is not None:
        lo, hi = float(cabinet.lower[2]), float(cabinet.upper[2])
        return {h.mark: names[int(np.clip((h.position[2] - lo) / max(hi - lo, 1e-6) * 3, 0, 2))] for h in handles}
    if len(handles) == 3:
        return {h.mark: names[i] for i, h in enumerate(handles)}
    return {}


def _handle_bar(m: Mark, cabinet: Mark | None) -> np.ndarray:
    """(3,) centre of a handle's bar: the mark also holds the posts back to the drawer
    front, so take the slice farthest out from the cabinet (or towards the robot)."""
    out = np.array([-m.axis[1], m.axis[0], 0.0])
    away = (m.position - cabinet.position) if cabinet is not None else -m.position
    if np.dot(out[:2], away[:2]) < 0:
        out = -out
    pts = m.points.astype(np.float64)
    proj = pts @ out
    outer = pts[proj >= proj.max() - HANDLE_BAR_DEPTH]
    along = (outer - m.position) @ m.axis
    mid_along = (np.percentile(along, 98) + np.percentile(along, 2)) / 2
    centre = m.position + mid_along * m.axis
    centre = centre + (float(outer.mean(axis=0) @ out) - float(centre @ out)) * out
    centre[2] = m.position[2]
    return centre


class OfflineSelector:
    """Selects marks by the vocabulary, offline and deterministic."""

    name = "offline"

    def select(self, instruction: str, segmentation: Segmentation, images: Mapping[str, np.ndarray]) -> SceneContext:
        kinds = relevant_kinds(instruction)
        labelled = {}
        for m in segmentation.marks:
            kind = classify(m, kinds, segmentation.table_height)
            if kind is not None:
                labelled[m.mark] = kind
        return build_context(segmentation, labelled, source="som+offline")
