"""The offline selector on marks built by hand: the parts the vocabulary knows of (a lamp's
socket, a bulb's holder, a rack's slots), the kinds an instruction implies, and the
objects of the newer tasks told apart by size (cups from blocks, lids from buttons)."""

from __future__ import annotations

import numpy as np

from gravmad_core.foundation.selector import OfflineSelector, build_context, classify, relevant_kinds
from gravmad_core.foundation.som import Segmentation, lift_mark

STEP = 0.004  # m between surface points, about a 256 px camera's at a metre


def cylinder(x: float, y: float, radius: float, z0: float, z1: float) -> np.ndarray:
    """(N, 3) points on the side and the top disk of an upright cylinder."""
    a = np.linspace(0, 2 * np.pi, max(8, int(2 * np.pi * radius / STEP)), endpoint=False)
    zs = np.arange(z0, z1, STEP)
    side = np.array([(x + radius * np.cos(t), y + radius * np.sin(t), z) for t in a for z in zs])
    g = np.arange(-radius, radius + 1e-9, STEP)
    top = np.array([(x + u, y + v, z1) for u in g for v in g if u * u + v * v <= radius * radius])
    return np.concatenate([side, top])


def box(centre, size) -> np.ndarray:
    """(N, 3) points filling an axis-aligned box (its surface is all a camera sees; filled is simpler)."""
    axes = [np.arange(c - s / 2, c + s / 2 + 1e-9, STEP) for c, s in zip(centre, size)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def segmentation(*parts: tuple[np.ndarray, tuple[float, float, float]]) -> Segmentation:
    marks = tuple(lift_mark(i + 1, pts, np.tile(rgb, (len(pts), 1))) for i, (pts, rgb) in enumerate(parts))
    return Segmentation(marks, {}, np.array([0.0, 0.0, 1.0, 0.0]), 0.0)


RED, GREY = (0.93, 0.0, 0.0), (0.28, 0.28, 0.3)


def test_a_bulb_is_split_from_the_holder_of_its_colour():
    # bulb 3.2 cm across standing 6 cm tall in a 5 cm, 2 cm tall holder: one red mark
    pts = np.concatenate([cylinder(0.4, 0.1, 0.025, 0.0, 0.02), cylinder(0.4, 0.1, 0.016, 0.02, 0.08)])
    ctx = build_context(segmentation((pts, RED)), {1: "bulb"}, "test")
    bulb, holder = ctx.get("bulb_1"), ctx.get("holder_1")
    assert bulb.color == holder.color == "red"
    # Its bottom is the holder's top face (the rim around it), not the slice above: where the hand
    # holds it above its bottom decides how deep it goes into the lamp.
    np.testing.assert_allclose([bulb.lower[2], bulb.upper[2], holder.upper[2]], [0.02, 0.08, 0.02], atol=0.0015)
    assert bulb.extent[0] < 0.04 < holder.extent[0]


def test_a_lamp_takes_the_socket_standing_on_it():
    seg = segmentation((box((0.5, 0.0, 0.03), (0.08, 0.08, 0.06)), GREY),
                       (box((0.5, 0.0, 0.073), (0.056, 0.056, 0.025)), (0.8, 0.75, 0.48)),
                       (box((0.3, 0.0, 0.02), (0.04, 0.04, 0.04)), RED))  # not on the lamp
    kinds = {m.mark: k for m in seg.marks if (k := classify(m, ["lamp"], 0.0))}
    assert kinds == {1: "lamp"}
    lamp, = build_context(seg, kinds, "test").objects
    assert abs(lamp.upper[2] - 0.086) < 0.005 and lamp.extent[0] < 0.09


def test_a_rack_has_three_slots_named_from_the_robots_left():
    seg = segmentation((box((0.53, 0.06, 0.04), (0.1, 0.28, 0.08)), (0.47, 0.31, 0.19)))
    ctx = build_context(seg, {1: "rack"}, "test")
    slots = {o.attributes["placement"]: o for o in ctx.of_kind("slot")}
    np.testing.assert_allclose([slots[p].position[1] for p in ("left", "middle", "right")],
                               [0.06 + 0.0933, 0.06, 0.06 - 0.0933], atol=0.005)
    assert all(abs(s.extent[1] - 0.0933) < 0.005 and s.upper[2] > 0.075 for s in slots.values())


def test_a_holders_wells_stand_on_its_base_plate_not_on_the_table():
    # a 28 cm cup holder: a 1 cm base plate seen from above, walls 2.5 cm tall around and
    # between its three wells
    g = np.arange(-0.14, 0.14 + 1e-9, STEP)
    plate = np.array([(0.5 + u, y, 0.01) for u in np.arange(-0.05, 0.05 + 1e-9, STEP) for y in g])
    walls = np.concatenate([box((0.5, y, 0.0125), (0.1, 0.006, 0.025)) for y in (-0.14, -0.0467, 0.0467, 0.14)]
                           + [box((x, 0.0, 0.0125), (0.006, 0.28, 0.025)) for x in (0.45, 0.55)])
    ctx = build_context(segmentation((np.concatenate([plate, walls]), (0.6, 0.6, 0.1))), {1: "holder"}, "test")
    wells = ctx.of_kind("well")
    assert len(wells) == 3
    for w in wells:
        np.testing.assert_allclose([w.lower[2], w.upper[2]], [0.01, 0.025], atol=0.002)


def test_instructions_imply_the_parts_they_need():
    assert {"jar", "lid"} <= relevant_kinds("close the red jar")
    assert {"bulb", "lamp", "holder"} <= relevant_kinds("screw in the red light bulb")
    assert "zone" in relevant_kinds("place 2 of the red cubes on top of each other")


def test_cups_blocks_lids_and_buttons_are_told_apart_by_size():
    seg = segmentation((cylinder(0.4, 0.1, 0.026, 0.0, 0.072), RED),  # a cup
                       (box((0.5, 0.0, 0.015), (0.03, 0.03, 0.03)), RED),  # a pile's block
                       (cylinder(0.4, -0.1, 0.031, 0.0, 0.025), (0.6, 0.6, 0.62)),  # a lid
                       (box((0.55, -0.2, 0.02), (0.07, 0.07, 0.04)), (0.5, 0.5, 0.5)),  # a grey button
                       (box((0.3, -0.2, 0.02), (0.1, 0.1, 0.04)), (0.75, 0.75, 0.75)))  # a large button
    kinds = ["block", "cup", "lid", "button", "jar"]
    assert [classify(m, kinds, 0.0) for m in seg.marks] == ["cup", "block", "lid", "button", "button"]


def test_the_offline_selector_labels_only_what_the_instruction_needs():
    seg = segmentation((cylinder(0.4, 0.1, 0.028, 0.0, 0.09), RED), (cylinder(0.4, -0.1, 0.031, 0.0, 0.025),
                                                                     (0.6, 0.6, 0.62)),
                       (box((0.55, -0.2, 0.02), (0.07, 0.07, 0.04)), (0.5, 0.5, 0.5)))
    ctx = OfflineSelector().select("close the red jar", seg, {})
    assert sorted(o.kind for o in ctx.objects) == ["jar", "lid"]


def test_touching_blocks_of_one_colour_are_split():
    # two 3 cm grey blocks 3 mm apart: the segmenter gives one mark, too long for a block
    pts = np.concatenate([box((0.40, -0.15, 0.015), (0.03, 0.03, 0.03)), box((0.40, -0.117, 0.015), (0.03, 0.03, 0.03))])
    seg = segmentation((pts, (0.5, 0.5, 0.5)), (box((0.45, 0.1, 0.015), (0.03, 0.03, 0.03)), RED))
    assert classify(seg.marks[0], ["block"], 0.0) is None
    ctx = OfflineSelector().select("stack the cups on the cup whose color is the most common among the blocks", seg, {})
    blocks = ctx.of_kind("block")
    assert [o.color for o in blocks] == ["gray", "gray", "red"]
    np.testing.assert_allclose([o.position[1] for o in blocks[:2]], [-0.15, -0.117], atol=0.004)

