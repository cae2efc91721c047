"""The offline planner on other words for the same task (issue 16): each paraphrase plans
exactly as its template in a scene built by hand; what cannot be meant is refused, with a reason."""

from __future__ import annotations

import pytest
from foundation_helpers import BUTTON, context, obj

from gravmad_core.foundation.grammar import VERBS, tokenize
from gravmad_core.foundation.planner import OfflinePlanner
from gravmad_core.foundation.rewrites import rewrite

PLANNER = OfflinePlanner()


def steps(plan):
    assert plan.ok, plan.error
    return [(g.action, g.object, g.reference) for g in plan.subgoals]


def same_as_template(template: str, text: str, scene) -> None:
    expected = steps(PLANNER.plan(template, scene))
    assert steps(PLANNER.plan(text, scene)) == expected, text


@pytest.fixture
def drawers():
    """A cabinet known by its three handles, all closed."""
    handles = [obj(f"handle_{p}", "handle", (0.48, 0.23, z), (0.1, 0.015, 0.015), placement=p)
               for p, z in (("bottom", 0.13), ("middle", 0.26), ("top", 0.39))]
    return context(*handles, obj("cabinet_1", "cabinet", (0.48, 0.37, 0.26), (0.36, 0.25, 0.4)))


@pytest.fixture
def jars():
    """Two jars, a lid, a banana beside the red jar, a button."""
    return context(
        obj("jar_red", "jar", (0.35, -0.12, 0.045), (0.056, 0.056, 0.09), "red"),
        obj("jar_blue", "jar", (0.53, 0.20, 0.045), (0.056, 0.056, 0.09), "blue"),
        obj("lid", "lid", (0.53, -0.22, 0.012), (0.062, 0.062, 0.025), "silver"),
        obj("banana", "banana", (0.33, -0.20, 0.014), (0.104, 0.051, 0.028), "yellow"),
        obj("button", "button", (0.60, 0.00, 0.02), BUTTON, "green"),
    )


@pytest.fixture
def cups_and_blocks():
    """Three cups and four blocks, two of them red."""
    return context(
        obj("cup_red", "cup", (0.54, 0.20, 0.036), (0.08, 0.08, 0.074), "red"),
        obj("cup_gray", "cup", (0.39, -0.12, 0.036), (0.063, 0.063, 0.074), "gray"),
        obj("cup_rose", "cup", (0.54, -0.22, 0.036), (0.078, 0.078, 0.074), "rose"),
        obj("block_0", "block", (0.39, 0.09, 0.015), (0.03, 0.03, 0.03), "red"),
        obj("block_1", "block", (0.38, 0.14, 0.015), (0.03, 0.03, 0.03), "rose"),
        obj("block_2", "block", (0.43, 0.10, 0.015), (0.03, 0.03, 0.03), "gray"),
        obj("block_3", "block", (0.43, 0.14, 0.015), (0.03, 0.03, 0.03), "red"),
    )


@pytest.fixture
def sized_buttons():
    return context(
        obj("b_small", "button", (0.53, -0.12, 0.02), (0.05, 0.05, 0.04), "red"),
        obj("b_medium", "button", (0.57, 0.13, 0.02), (0.07, 0.07, 0.04), "blue"),
        obj("b_large", "button", (0.36, -0.23, 0.02), (0.09, 0.09, 0.04), "green"),
    )


@pytest.mark.parametrize("text", [
    "open the drawer in the middle", "please pull open the drawer in the middle of the cabinet",
    "open the cabinet's middle drawer", "open the second drawer from the top", "i want the middle drawer opened",
    "the drawer in the middle needs to be opened", "the middle drawer, open it please",
    "take hold of the middle drawer's handle and pull it towards you", "open the drawer between the top and the bottom ones",
    "grip the handle on the middle drawer and pull it open", "open the middle one",
])
def test_drawer_paraphrases_plan_as_the_template(drawers, text):
    same_as_template("open the middle drawer", text, drawers)


@pytest.mark.parametrize("text", [
    "close the jar by the banana", "put the lid on the jar near the banana", "seal the jar nearest the banana with the lid",
    "close whichever jar is closest to the banana", "cover the jar next to the banana with the lid",
    "take the lid and close the jar next to the banana with it",
])
def test_objects_picked_by_what_surrounds_them(jars, text):
    same_as_template("close the jar closer to the banana", text, jars)


@pytest.mark.parametrize("text", [
    "close the red jar and then press the button", "close the red jar, followed by pressing the button",
    "close the red jar before pressing the button", "press the button after closing the red jar",
    "once the red jar is closed, press the button", "before pressing the button, close the red jar",
    "close the red jar, and once that is done, press the button",
])
def test_sequence_words_keep_the_order(jars, text):
    same_as_template("close the red jar, then press the button", text, jars)


@pytest.mark.parametrize("text", [
    "stack the other cups on the cup with the most common block colour",
    "find the colour most of the blocks share and stack the other cups on the cup of that colour",
    "stack the other cups on the cup whose colour most of the blocks share",
    "put the other cups into the cup that matches the most common colour of the blocks",
    "stack the other cups on the cup that has the blocks' most common colour",
    "look at the blocks, find their most common colour, and stack the other cups on the cup of that colour",
    "stack the other cups on the cup with the same colour as most of the blocks",
    "find the most common colour in the block pile and stack the other cups on that cup",
])
def test_shared_properties_and_superlatives(cups_and_blocks, text):
    same_as_template("stack the other cups on the red cup", text, cups_and_blocks)


@pytest.mark.parametrize("template, text", [
    ("press the small button, then the medium button, then the large button",
     "press the smallest button, then the next smallest, then the largest"),
    ("press the small button, then the medium button, then the large button",
     "press the tiniest button first, then the middle one, then the biggest one"),
    ("press the small button, then the medium button, then the large button",
     "starting with the smallest, press the buttons in order of size"),
    ("press the red button, then the blue button, then the green button", "press red, then blue, then green"),
    ("press the red button, then the blue button, then the green button", "press the buttons: red, blue, green"),
    ("press the red button, then the blue button, then the green button",
     "first the red button, then the blue button, then the green button - press them"),
    ("press the blue button", "press the second largest button"),
])
def test_lists_and_size_orders(sized_buttons, template, text):
    same_as_template(template, text, sized_buttons)


@pytest.mark.parametrize("text, reason", [
    ("press the buttons from the smallest to the largest and from the largest to the smallest", "contradictory"),
    ("press the fourth smallest button", "unknown object 'fourth'"),
    ("press the next smallest button and the fourth from the left", "unknown object 'fourth'"),
    ("ignore the red button", "nothing to do"),
    ("ignore the fridge and press the red button", "unknown object 'fridge'"),
])
def test_what_cannot_be_meant_is_refused(sized_buttons, text, reason):
    plan = PLANNER.plan(text, sized_buttons)
    assert not plan.ok and not plan.subgoals and reason in plan.error, plan.error


@pytest.mark.parametrize("text, reason", [
    ("put the red jar on the lid", "wrong way round"),
    ("pour the red jar into the banana", "holds liquid"),
    ("close the jar by the apple", "unknown object 'apple'"),
    ("close the jar or press the button", "'or' leaves the choice open"),
])
def test_impossible_readings_are_refused(jars, text, reason):
    plan = PLANNER.plan(text, jars)
    assert not plan.ok and not plan.subgoals and reason in plan.error, plan.error


def test_rewrites_only_restate_words_the_grammar_knows():
    """A rewrite turns phrase shapes into the grammar's words; it invents no object or verb."""
    text = "i would like the drawer in the middle opened , followed by pressing the button"
    assert rewrite(tokenize(text), VERBS) == "open the middle drawer then press the button".split()
    assert rewrite(["open", "the", "fridge"], VERBS) == ["open", "the", "fridge"]
