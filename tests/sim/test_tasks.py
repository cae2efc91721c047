"""The task API: every task builds, names its objects, phrases its instruction, and its
expert succeeds; bad variations are refused."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from sim_bridge.tasks import TASKS, LayoutError, TaskKind, UnknownTaskError, make_task, task_class
from sim_bridge.tasks.assets import scatter
from sim_bridge.tasks.slide_block import SlideBlockToColorTarget
from sim_bridge.world.world import World

PAPER_TASKS = {
    "open_drawer": 3, "slide_block_to_color_target": 4, "push_buttons": 50, "meat_off_grill": 2,
    "close_drawer": 3, "open_drawer_small": 3, "push_button_light": 20, "meat_on_grill": 2,
}


@pytest.fixture(scope="module")
def world():
    w = World(("front",), image_size=64)
    yield w
    w.close()


def test_suite_has_the_papers_tasks_and_variation_counts():
    assert {n: TASKS[n].variation_count for n in PAPER_TASKS} == PAPER_TASKS
    assert TASKS["push_button_light"].max_steps == 3
    assert all(TASKS[n].max_steps == 25 for n in PAPER_TASKS if n != "push_button_light")
    assert TASKS["close_drawer"].kind is TaskKind.TOUCH and TASKS["open_drawer"].kind is TaskKind.GRASPING


@pytest.mark.parametrize("name", sorted(PAPER_TASKS))
def test_every_variation_builds_with_objects_and_instruction(world, name):
    cls = task_class(name)
    for variation in range(cls.variation_count):
        task = make_task(name, world, variation, seed=variation)
        assert task.instruction in task.instructions()
        objects = task.objects()
        assert objects and all(len(o.position) == 3 and min(o.extent) >= 0 for o in objects)
        assert not task.success(), f"{name} v{variation} is done before anything moved"


def test_instructions_name_the_variation(world):
    assert "top" in make_task("open_drawer", world, 2, 0).instruction
    assert "steak" in make_task("meat_on_grill", world, 1, 0).instruction
    assert "blue" in make_task("slide_block_to_color_target", world, 1, 0).instruction
    task = make_task("push_buttons", world, 45, 0)
    assert len(task.targets) == 3 and task.instruction.count("then") == 2


def test_scene_is_a_function_of_variation_and_seed(world):
    a = [o.position for o in make_task("meat_off_grill", world, 0, 7).objects()]
    b = [o.position for o in make_task("meat_off_grill", world, 0, 8).objects()]
    c = [o.position for o in make_task("meat_off_grill", world, 0, 7).objects()]
    assert a == c and a != b


@pytest.mark.parametrize("bad", [-1, 3, 99])
def test_variation_out_of_range_is_refused(world, bad):
    with pytest.raises(ValueError, match="out of range 0..2"):
        make_task("open_drawer", world, bad, 0)


def test_unknown_task_lists_the_known_ones():
    with pytest.raises(UnknownTaskError) as e:
        task_class("open_the_pod_bay_doors")
    assert "open_drawer" in str(e.value)


@pytest.mark.parametrize("name", sorted(PAPER_TASKS))
def test_expert_succeeds(world, runner, name):
    cls = task_class(name)
    variation = cls.variation_count - 1
    task = make_task(name, world, variation, seed=11)
    runner.run(task)
    assert task.success(), f"{name} v{variation}: the expert failed"


def test_wrong_order_fails_push_buttons(world, runner):
    task = make_task("push_buttons", world, 20, 0)  # two targets
    first, second = task.targets
    runner.run_waypoints(task, task.press_in_order([second, first]))
    assert task.presses[:2] == [second, first]
    assert not task.success()


def test_push_button_light_fails_after_a_wrong_first_press(world, runner):
    task = make_task("push_button_light", world, 3, 0)
    wrong = next(c for c in task.colors if c != task.targets[0])
    runner.run_waypoints(task, task.press_in_order([wrong, task.targets[0]]))
    assert task.presses == [wrong, task.targets[0]]
    assert not task.success()


def test_drawer_success_follows_the_joint(world):
    task = make_task("open_drawer", world, 1, 0)
    p.resetJointState(task.body, 1, 0.2, physicsClientId=world.client)
    assert task.success()
    p.resetJointState(task.body, 1, 0.1, physicsClientId=world.client)
    assert not task.success()
    assert np.isclose(task.opening(), 0.1)


def test_scatter_gives_up_on_a_table_too_small_with_the_constraints():
    rng = np.random.default_rng(0)
    assert len(scatter(rng, 3, 0.1)) == 3
    with pytest.raises(LayoutError, match=r"4 objects 0\.3 m apart in x \(0\.34, 0\.58\)"):
        scatter(rng, 4, 0.3)
    with pytest.raises(LayoutError, match="0.5 m clear of 1 other"):
        scatter(rng, 1, 0.0, avoid=[np.array([0.46, 0.0])], avoid_gap=0.5)


class _CrowdedSlide(SlideBlockToColorTarget):
    name = "crowded_slide"

    def build(self) -> None:
        scatter(self.rng, 6, 0.4)


def test_a_scene_that_cannot_be_laid_out_names_the_task(world):
    with pytest.raises(LayoutError, match="crowded_slide variation 1 seed 7: cannot place 6 objects 0.4 m apart"):
        _CrowdedSlide(world, 1, 7)


def test_the_jitter_switch_moves_the_bodies_by_its_amount_and_nothing_else(world, monkeypatch):
    from sim_bridge.tasks.base import JITTER_ENV

    def positions(task):
        return {n: np.asarray(p.getBasePositionAndOrientation(b, physicsClientId=world.client)[0])
                for b, n in task.world.names.items()}

    monkeypatch.delenv(JITTER_ENV, raising=False)  # the plain scene, also when the whole suite runs jittered
    plain = make_task("slide_block_to_color_target", world, 1, 3)
    before, instruction = positions(plain), plain.instruction
    monkeypatch.setenv(JITTER_ENV, "1e-6")
    jittered = make_task("slide_block_to_color_target", world, 1, 3)
    after = positions(jittered)
    assert jittered.instruction == instruction and after.keys() == before.keys()
    shift = max(float(np.abs(after[n] - before[n]).max()) for n in before)
    assert 0 < shift < 1e-4  # the jitter, and what settling makes of it
    for bad in ("one micron", "-1", "0.5"):
        monkeypatch.setenv(JITTER_ENV, bad)
        with pytest.raises(ValueError, match=JITTER_ENV):
            make_task("slide_block_to_color_target", world, 1, 3)
