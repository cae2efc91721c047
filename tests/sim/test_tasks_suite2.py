"""The second part of the task suite (issue 7): registration, scenes, experts, success criteria
that need the real motion (screwing, pouring, order), and bit-identical episodes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as p
import pytest
from scipy.spatial.transform import Rotation

from gravmad_core.data.episodes import encode_episode
from sim_bridge.foundation_glue import expert_subgoals
from sim_bridge.recording import record_episode
from sim_bridge.tasks import TASKS, TaskKind, make_task, task_class
from sim_bridge.tasks.assets import COLOR_NAMES, PANDA_FINGER_LINKS, grasped, touched
from sim_bridge.tasks.jars import JAR_HEIGHT, LID_HALF_HEIGHT
from sim_bridge.world.world import World

SUITE2 = {  # the paper's variation counts
    "close_jar": 20, "light_bulb_in": 20, "put_item_in_drawer": 3, "stack_blocks": 60,
    "insert_onto_square_peg": 20, "stack_cups": 20, "place_cups": 3, "place_wine_at_rack_location": 3,
    "close_jar_banana": 2, "close_jar_distractor": 20, "condition_block": 72, "stack_cups_blocks": 20,
    "push_buttons_shape": 20, "button_close_jar": 20, "pour_from_cup_to_cup": 20,
}


@pytest.fixture(scope="module")
def world():
    w = World(("front",), image_size=32)
    yield w
    w.close()


def test_suite2_is_registered_with_the_papers_variation_counts():
    assert {n: TASKS[n].variation_count for n in SUITE2} == SUITE2
    assert len(TASKS) == 23
    assert TASKS["push_buttons_shape"].kind is TaskKind.TOUCH
    assert all(TASKS[n].kind is TaskKind.GRASPING for n in SUITE2 if n != "push_buttons_shape")


@pytest.mark.parametrize("name", sorted(SUITE2))
def test_variations_build_unsolved_with_objects_and_instruction(world, name):
    count = task_class(name).variation_count
    for variation in sorted({0, count // 2, count - 1}):
        task = make_task(name, world, variation, seed=variation)
        assert task.instruction in task.instructions()
        objects = task.objects()
        assert objects and all(len(o.position) == 3 and min(o.extent) >= 0 for o in objects)
        assert not task.success(), f"{name} v{variation} is done before anything moved"


def test_instructions_name_the_variation(world):
    assert COLOR_NAMES[3] in make_task("close_jar", world, 3, 0).instruction
    assert COLOR_NAMES[7] in make_task("light_bulb_in", world, 7, 0).instruction
    assert "top" in make_task("put_item_in_drawer", world, 2, 0).instruction
    assert "left" in make_task("place_wine_at_rack_location", world, 0, 0).instruction
    stack = make_task("stack_blocks", world, 45, 0)  # 4 blocks of colour 5
    assert "4" in stack.instruction and COLOR_NAMES[5] in stack.instruction
    condition = make_task("condition_block", world, 40, 0)  # no black block: v >= 36
    assert "black" not in condition.colors and condition.count == 2 + (40 // 18) % 2


@pytest.mark.parametrize("name", sorted(SUITE2))
def test_expert_succeeds(world, runner, name):
    variation = task_class(name).variation_count - 1
    task = make_task(name, world, variation, seed=3)
    runner.run(task)
    assert task.success(), f"{name} v{variation}: the expert failed"


def test_blocks_come_free_of_the_fingers(world, runner):
    # v4 seed 2: gripped 5 mm above its centre, the first block stayed locked between the
    # opening fingers and the next move started in collision with it.
    task = make_task("stack_blocks", world, 4, seed=2)
    runner.run(task)
    assert task.success()


def _push_against_a_finger(world: World, block: int) -> None:
    """Move `block` sideways until it presses 1 mm into one open finger, and update the contacts
    (no physics step, which would push it out): the state a block that slid in the grip leaves."""
    nearest = min(p.getClosestPoints(block, world.robot.body_id, 0.1, linkIndexB=PANDA_FINGER_LINKS[0],
                                     physicsClientId=world.client), key=lambda c: c[8])
    normal, distance = np.asarray(nearest[7]), nearest[8]  # from the finger towards the block
    pos, orn = p.getBasePositionAndOrientation(block, physicsClientId=world.client)
    p.resetBasePositionAndOrientation(block, np.asarray(pos) - (distance + 0.001) * normal, orn,
                                      physicsClientId=world.client)
    p.performCollisionDetection(physicsClientId=world.client)


def _first_release_stuck_to_a_finger(waypoints, world: World, done: list):
    """The waypoints, with the block of the first release pushed against a finger once the
    fingers have opened; every waypoint reached goes into `done`."""
    stuck = False
    for waypoint in waypoints:
        yield waypoint
        done.append(waypoint)
        if not stuck and _is_release(done, len(done) - 1):
            block = world.body(waypoint.allowed[0])
            _push_against_a_finger(world, block)
            assert touched(world, block) and not grasped(world, block)
            stuck = True


def _is_release(waypoints: list, k: int) -> bool:
    return k > 0 and waypoints[k].gripper == "open" and waypoints[k - 1].gripper == "close"


def test_a_block_stuck_to_a_finger_is_gripped_again_and_is_no_sub_goal(world, runner):
    # The situation is built, not left to a seed: whether a block slides in the grip and stays
    # on a finger depends on float rounding, which differs between CPUs.
    task = make_task("stack_blocks", world, 0, seed=0)  # two blocks, each moved onto the zone
    done: list = []
    runner.run_waypoints(task, _first_release_stuck_to_a_finger(task.expert(), world, done))
    assert task.success()
    release = next(k for k in range(len(done)) if _is_release(done, k))
    assert [(w.gripper, w.recovery) for w in done[release + 1:release + 3]] == [("close", True), ("open", True)]
    task = make_task("stack_blocks", world, 0, seed=0)
    expert, done = task.expert, []
    task.expert = lambda: _first_release_stuck_to_a_finger(expert(), world, done)
    assert len(expert_subgoals(task, runner)) == 2 * task.count  # a grasp and a release each: the regrip is none
    assert any(w.recovery for w in done)


def test_ring_starts_clear_of_the_spokes(world):
    # v4 seed 2 once put the ring 0.4 mm from the spokes' plate: lifting it started in collision.
    for seed in range(10):
        task = make_task("insert_onto_square_peg", world, 4, seed)
        clearance = min(c[8] for c in p.getClosestPoints(world.body("ring"), world.body("spokes"), 0.3,
                                                         physicsClientId=world.client))
        assert clearance > 0.01, f"seed {seed}: ring {clearance * 100:.1f} cm from the spokes"


def _seat_lid(task) -> None:
    """Put the lid on the target jar by hand (the test's teleport, not the task's)."""
    xy = task.jar_xy[task.target_color]
    p.resetBasePositionAndOrientation(task.lid, (*xy, JAR_HEIGHT + LID_HALF_HEIGHT), (0, 0, 0, 1),
                                      physicsClientId=task.world.client)


def _turn_lid(task, total: float, steps: int = 12) -> None:
    """Turn the seated lid about the vertical by `total` rad (anticlockwise positive), a tick a step."""
    for k in range(1, steps + 1):
        pos, _ = p.getBasePositionAndOrientation(task.lid, physicsClientId=task.world.client)
        orn = Rotation.from_euler("z", total * k / steps).as_quat()
        p.resetBasePositionAndOrientation(task.lid, pos, orn, physicsClientId=task.world.client)
        task.world.tick()


def test_a_lid_needs_the_clockwise_turn_on_the_jar(world):
    task = make_task("close_jar", world, 2, 0)
    _seat_lid(task)
    task.world.tick()
    assert task.screw.seated() and not task.success()  # on the jar but not screwed
    _turn_lid(task, +np.pi / 2)  # the wrong way
    assert task.screw.seated() and not task.success()
    _seat_lid(task)
    _turn_lid(task, -np.pi / 2)
    assert task.success() and task.screw.turned == pytest.approx(np.pi / 2, abs=0.05)


def test_lifting_the_lid_off_loses_the_turn(world):
    task = make_task("close_jar", world, 4, 1)
    _seat_lid(task)
    _turn_lid(task, -np.pi / 2)
    assert task.success()
    pos, orn = p.getBasePositionAndOrientation(task.lid, physicsClientId=world.client)
    p.resetBasePositionAndOrientation(task.lid, (pos[0], pos[1], pos[2] + 0.05), orn, physicsClientId=world.client)
    world.tick()
    _seat_lid(task)
    world.tick()
    assert task.screw.turned == 0.0 and not task.success()


def test_lid_on_the_other_jar_does_not_close_the_target(world):
    task = make_task("close_jar_banana", world, 0, 2)
    other = next(c for c in task.colors if c != task.target_color)
    p.resetBasePositionAndOrientation(task.lid, (*task.jar_xy[other], JAR_HEIGHT + LID_HALF_HEIGHT), (0, 0, 0, 1),
                                      physicsClientId=world.client)
    _turn_lid(task, -np.pi / 2)
    assert not task.success()
    banana = np.asarray(p.getBasePositionAndOrientation(world.body("banana"), physicsClientId=world.client)[0][:2])
    distance = {c: np.linalg.norm(banana - xy) for c, xy in task.jar_xy.items()}
    assert min(distance, key=distance.get) == task.target_color


def test_button_before_the_jar_fails_button_close_jar(world, runner):
    task = make_task("button_close_jar", world, 5, 0)
    waypoints = list(task.expert())
    press, closing = waypoints[-2:], waypoints[:6]  # the press first, then the jar
    # The move to the jar starts on the pressed cap, which it may therefore touch.
    closing[0] = dataclasses.replace(closing[0], allowed=closing[0].allowed + press[-1].allowed)
    runner.run_waypoints(task, press + closing)
    assert task.jar_closed() and not task.success()


def test_pouring_is_judged_by_the_particles_in_the_target(world):
    task = make_task("pour_from_cup_to_cup", world, 6, 0)
    assert task.in_cup(task.source) == len(task.particles) and task.in_cup(task.target) == 0
    bottom, _ = task.cup_pose(task.target)
    for k, body in enumerate(task.particles):  # a column inside the target cup, by hand
        p.resetBasePositionAndOrientation(body, (bottom[0], bottom[1], bottom[2] + 0.01 + 0.002 * k), (0, 0, 0, 1),
                                          physicsClientId=world.client)
    assert task.success()


@pytest.mark.parametrize("name, variation", [("pour_from_cup_to_cup", 2), ("close_jar_distractor", 9)])
def test_same_task_variation_seed_gives_identical_bytes(world, runner, name, variation):
    first, _ = record_episode(world, runner, name, variation, 4)
    record_episode(world, runner, "close_jar", 1, 0)  # something else in between
    again, _ = record_episode(world, runner, name, variation, 4)
    assert encode_episode(first) == encode_episode(again)


def test_another_seed_gives_another_episode(world, runner):
    a, _ = record_episode(world, runner, "close_jar_distractor", 9, 4)
    b, _ = record_episode(world, runner, "close_jar_distractor", 9, 5)
    assert encode_episode(a) != encode_episode(b)
