"""Set-of-Mark selectors: which marks does the instruction need, and what are they?

`OfflineSelector` names marks by the scene vocabulary (size, shape, height above the
table, colour; vocabulary.py) and keeps those of the kinds the instruction mentions (and
the kinds they imply: a drawer needs its handles and the cabinet). The VLM selector
(llm_backend.py) asks a vision-language model the same question with the marked image.
Both return a SceneContext; positions come from the marks, never from the model.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterable, Mapping

import numpy as np
from scipy.cluster.vq import ClusterError, kmeans2

from .context import SceneContext, SceneObject
from .som import Mark, Segmentation, lift_mark
from .vocabulary import NOUNS, Noun, noun, noun_for_word

ELEVATED = 0.02  # m: a mark whose bottom is this far above the table does not stand on it
ON_TABLE = 0.01  # m: ... and one whose bottom is within this stands on it
PROTOTYPE_DISTANCE = 0.2  # rgb distance (0..1) within which a mark has a noun's fixed colour
HANDLE_BAR_DEPTH = 0.015  # m: the outermost slice of a handle mark taken as its bar
ELONGATED = 1.8  # length : width of an elongated footprint (a handle with its posts: ~2-3)
SQUARE = 1.5  # ... and the most of a roughly square one
PART_GAP = 0.015  # m: a part standing on an object has its bottom within this of the object's top
SLICE = 0.005  # m: the height of the horizontal slices in which a mark's width is measured
NARROWING = 0.8  # a slice narrower than this times the mark's bottom slice is above its base
RIM_MARGIN = 0.003  # m: a base's points this far outside the object standing on it are its rim
COMPARTMENTS = ("right", "middle", "left")  # by increasing y: the robot's left is +y
MIN_DIVIDED_LENGTH = 0.2  # m: a rack or a cup holder has compartments, a bulb's 5 cm holder none
COMPARTMENT_CORE = 0.25  # the middle of a compartment's footprint, as a fraction of its size each way
MIN_FLOOR_POINTS = 10  # points seen there to measure its floor (fewer: something stands in it)
MAX_TOUCHING = 4  # the most touching objects of one kind and colour a mark is split into (a pile of blocks)

IMPLIED: dict[str, tuple[str, ...]] = {
    "drawer": ("handle", "cabinet"),
    "handle": ("cabinet",),
    "meat": ("chicken", "steak"),
    "jar": ("lid",),  # closing a jar is putting its lid on
    "bulb": ("lamp", "holder"),  # a bulb comes from its holder and goes into the lamp
    "block": ("zone",),  # blocks are stacked on the stacking zone when there is one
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


def split_touching(m: Mark, n: Noun, table_height: float) -> list[Mark] | None:
    """The mark as k = 2..MAX_TOUCHING touching objects of one compact noun (the segmenter
    joins touching objects of one or a neighbouring colour): its points split by k-means on
    their xy, each part re-measured (its own colour), kept when every part fits the noun;
    None when no k does."""
    if n.elongated is not False:
        return None
    pts = m.points.astype(np.float64)
    for k in range(2, MAX_TOUCHING + 1):
        # deterministic seeds: each next one the point farthest from those chosen
        centres = [pts[int(np.argmax(np.linalg.norm(pts[:, :2] - pts[:, :2].mean(axis=0), axis=1))), :2]]
        while len(centres) < k:
            d = np.min([np.linalg.norm(pts[:, :2] - c, axis=1) for c in centres], axis=0)
            centres.append(pts[int(np.argmax(d)), :2])
        try:
            _, owner = kmeans2(pts[:, :2], np.array(centres), iter=10, minit="matrix", missing="raise")
        except ClusterError:  # a part lost all its points: not k objects
            continue
        parts = [lift_mark(m.mark, pts[owner == j], m.point_rgb[owner == j]) for j in range(k)]
        if all(fits(n, p, table_height) for p in parts):
            return sorted(parts, key=lambda p: (float(p.position[0]), float(p.position[1])))
    return None


def build_context(segmentation: Segmentation, kinds_by_mark: Mapping[int, str], source: str) -> SceneContext:
    """The scene context of labelled marks: names, colours, handles' drawers and bars, and
    the parts the vocabulary knows of (a lamp's socket, a bulb's holder, a rack's slots)."""
    table = segmentation.table_height
    chosen = {m.mark: m for m in segmentation.marks if m.mark in kinds_by_mark}
    kinds = dict(kinds_by_mark)
    for number in sorted(chosen):
        if number in chosen and noun(kinds[number]).stacked_parts:
            chosen[number] = _with_stacked_parts(chosen[number], segmentation.marks, chosen, kinds)
    cabinets = [chosen[k] for k, kind in kinds.items() if kind == "cabinet"]
    # fragments of the same cabinet (plinth, top edge) are not cabinets of their own
    cabinet = max(cabinets, key=lambda m: len(m.points)) if cabinets else None
    handles = sorted((chosen[k] for k, kind in kinds.items() if kind == "handle"),
                     key=lambda m: float(m.position[2]))
    placement = _placements(handles, cabinet)
    objects = []
    for number in sorted(chosen):
        m, kind = chosen[number], kinds[number]
        if kind == "cabinet" and m is not cabinet:
            continue
        n = noun(kind)
        attributes = {"category": n.category} if n.category else {}
        position, extent, axis = m.position.copy(), m.extent.copy(), None
        color = None if n.prototype is not None else m.color
        if kind == "handle":
            position, axis = _handle_bar(m, cabinet), m.axis.copy()
            if number in placement:
                attributes["placement"] = placement[number]
        split = _split_base(m) if n.base is not None else None
        if split is not None:
            (position, extent), base = split
            objects.append(SceneObject(name=f"{n.base}_{number}", mark=number, kind=n.base, position=base[0],
                                       extent=base[1], color=color))
        objects.append(SceneObject(name=f"{kind}_{number}", mark=number, kind=kind, position=position,
                                   extent=extent, color=color, attributes=attributes, axis=axis))
        if n.divided_into is not None and m.length >= MIN_DIVIDED_LENGTH:
            objects += _compartments(m, n.divided_into)
    objects = [o for obj in objects for o in _touching(obj, chosen[obj.mark], table)]
    return SceneContext(tuple(objects), table_height=table, source=source)


def _touching(o: SceneObject, m: Mark, table_height: float) -> list[SceneObject]:
    """The object, or the touching objects of its kind its mark holds (split_touching)."""
    n = noun(o.kind)
    parts = None if o.mark != m.mark or o.kind == "handle" or fits(n, m, table_height) \
        else split_touching(m, n, table_height)
    if parts is None:
        return [o]
    return [dataclasses.replace(o, name=f"{o.name}_{i + 1}", position=p.position.copy(), extent=p.extent.copy(),
                                color=None if n.prototype is not None else p.color) for i, p in enumerate(parts)]


def _with_stacked_parts(m: Mark, marks: Iterable[Mark], chosen: dict[int, Mark], kinds: dict[int, str]) -> Mark:
    """The mark grown by the marks standing on its top within its footprint (transitively:
    a socket on a lamp's body); the parts leave `chosen` and `kinds`."""
    while True:
        parts = [p for p in marks if p.mark != m.mark and np.all(p.position[:2] >= m.lower[:2])
                 and np.all(p.position[:2] <= m.upper[:2]) and abs(float(p.lower[2] - m.upper[2])) <= PART_GAP]
        if not parts:
            return m
        points = np.concatenate([m.points] + [p.points for p in parts])
        lo, hi = points.min(axis=0), points.max(axis=0)
        m = dataclasses.replace(m, position=(lo + hi) / 2, extent=hi - lo, points=points,
                                point_rgb=np.concatenate([m.point_rgb] + [p.point_rgb for p in parts]))
        marks = [p for p in marks if p not in parts]
        for p in parts:
            chosen.pop(p.mark, None)
            kinds.pop(p.mark, None)


def _split_base(m: Mark) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None:
    """((position, extent) of the object, (position, extent) of its base): the mark split
    at the lowest slice narrower than NARROWING times its bottom slice; None when it does
    not narrow (no base seen)."""
    pts = m.points.astype(np.float64)
    z0 = float(pts[:, 2].min())
    level = np.floor((pts[:, 2] - z0) / SLICE).astype(int)

    def width(k: int) -> float:
        xy = pts[level == k, :2]
        return float(np.max(np.percentile(xy, 98, axis=0) - np.percentile(xy, 2, axis=0))) if len(xy) >= 5 else 0.0

    bottom = width(0)
    top = next((k for k in range(1, int(level.max()) + 1) if 0 < width(k) < NARROWING * bottom), None)
    if top is None:
        return None
    obj, base = pts[level >= top], pts[level < top]
    # The object stands on the base's top face, which the slices blur by up to one: that face shows
    # as a rim around the object (a holder's), whose height is the object's bottom and the base's top.
    lo, hi = obj.min(axis=0), obj.max(axis=0)
    rim = base[np.linalg.norm(base[:, :2] - (lo[:2] + hi[:2]) / 2, axis=1) > np.max(hi[:2] - lo[:2]) / 2 + RIM_MARGIN]
    face = float(np.percentile(rim[:, 2], 95)) if len(rim) >= 5 else float(base[:, 2].max())
    lo[2] = min(face, hi[2])
    base_lo, base_hi = base.min(axis=0), base.max(axis=0)
    base_hi[2] = max(face, base_lo[2])
    return ((lo + hi) / 2, hi - lo), ((base_lo + base_hi) / 2, base_hi - base_lo)


def _compartments(m: Mark, kind: str) -> list[SceneObject]:
    """Three compartments along the mark's long axis, named by increasing y, each from its
    floor (what is put in one stands there: the base plate under a rack's slot or a holder's
    well, not the table) up to the mark's top."""
    axis = m.axis / max(float(np.linalg.norm(m.axis)), 1e-9)
    across = np.array([-axis[1], axis[0], 0.0])
    third = m.length / 3
    extent = np.abs(axis) * third + np.abs(across) * m.width
    centres = sorted((m.position + k * third * axis for k in (-1, 0, 1)), key=lambda c: float(c[1]))
    objects = []
    for name, c in zip(COMPARTMENTS, centres):
        floor = _floor(m, c, axis, across, third)
        objects.append(SceneObject(
            name=f"{kind}_{m.mark}_{name}", mark=m.mark, kind=kind,
            position=np.array([c[0], c[1], (floor + m.upper[2]) / 2]),
            extent=np.array([extent[0], extent[1], m.upper[2] - floor]), attributes={"placement": name}))
    return objects


def _floor(m: Mark, centre: np.ndarray, axis: np.ndarray, across: np.ndarray, third: float) -> float:
    """The height of a compartment's floor: the median of the mark's points in the middle of
    its footprint (the cameras look down into it), or the mark's bottom when too few are seen."""
    d = m.points.astype(np.float64) - centre
    inner = (np.abs(d @ axis) < COMPARTMENT_CORE * third) & (np.abs(d @ across) < COMPARTMENT_CORE * m.width)
    if inner.sum() < MIN_FLOOR_POINTS:
        return float(m.lower[2])
    return float(np.median(m.points[inner, 2]))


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
            if kind is None:
                kind = next((n.kind for n in NOUNS if n.kind in kinds and n.recognised
                             and split_touching(m, n, segmentation.table_height)), None)
            if kind is not None:
                labelled[m.mark] = kind
        return build_context(segmentation, labelled, source="som+offline")
