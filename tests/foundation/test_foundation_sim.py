"""The detector -> planner -> composer pipeline in the real PyBullet scenes of the eight tasks,
against the experts' sub-goals; Set-of-Mark on the real four-camera renders; progress
tracking along a real expert run."""

from __future__ import annotations

import numpy as np
import pytest

from gravmad_core.foundation.context import Observation
from gravmad_core.foundation.detector import DetectionError, ManualDetector, SomDetector
from gravmad_core.foundation.planner import OfflinePlanner
from gravmad_core.foundation.progress import ProgressTracker
from gravmad_core.foundation.som import segment
from sim_bridge import foundation_glue as glue
from gravmad_core.keyposes import segment_episode
from sim_bridge.expert import ExpertRunner
from sim_bridge.recording import record_episode
from sim_bridge.tasks import make_task
from sim_bridge.world.world import World

# (task, variation, seed): seeds unlike the benchmark's (1000+)
SCENES = [("open_drawer", 2, 3), ("slide_block_to_color_target", 1, 3), ("push_buttons", 47, 3),
          ("meat_off_grill", 1, 3), ("close_drawer", 0, 3), ("open_drawer_small", 1, 3),
          ("push_button_light", 9, 3), ("meat_on_grill", 0, 3)]
PLACE_ERROR = 0.08  # m: a set-down spot is under-determined by the words (the success radius is 8 cm)


@pytest.fixture(scope="module")
def world():
    w = glue.make_world()
    yield w
    w.close()


def sequence(plan, names=lambda n: n):
    return [(names(g.object), names(g.reference) if g.reference else None, g.gripper_before, g.gripper_at)
            for g in plan.subgoals]


def reference(ref):
    return [(r.object, r.reference, r.gripper_before, r.gripper_at) for r in ref]


def tolerance(task_name: str, subgoal, detector: str) -> float:
    if subgoal.action.startswith("place"):
        return PLACE_ERROR
    if subgoal.action == "pull_open":  # a fixed 17 cm pull; the small drawer's expert pulls 15 cm
        return 0.025 if detector == "manual" else 0.03
    return 0.01 if detector == "manual" else 0.02


@pytest.mark.parametrize("name, variation, seed", SCENES)
def test_manual_and_som_plans_match_the_expert(world, name, variation, seed):
    task = make_task(name, world, variation, seed)
    obs, frames = glue.observe(task)
    ref = glue.expert_subgoals(task)
    manual = ManualDetector().detect(task.instruction, obs)
    # every phrasing of the task (at least three) gives the expert's sequence
    assert len(task.instructions()) >= 3
    for instruction in task.instructions():
        plan = OfflinePlanner().plan(instruction, manual)
        assert sequence(plan) == reference(ref), (instruction, plan.error)
        for g, r in zip(plan.subgoals, ref):
            assert np.linalg.norm(g.position - r.position) <= tolerance(name, g, "manual"), (instruction, g.text)
    result = SomDetector().run(task.instruction, obs)
    labels = glue.context_labels(result.context, glue.segment_labels(task, frames, result.segmentation),
                                  task)
    plan = OfflinePlanner().plan(task.instruction, result.context)
    assert plan.ok, (plan.error, result.context.describe())
    assert sequence(plan, labels.get) == reference(ref)
    for g, r in zip(plan.subgoals, ref):
        assert np.linalg.norm(g.position - r.position) <= tolerance(name, g, "som"), g.text
    # the marks drawn on each view: the views' own size, marks tinted somewhere
    assert all(im.shape == (256, 256, 3) for im in result.images.values())


def test_som_labels_colours_and_is_deterministic(world):
    task = make_task("push_buttons", world, 45, 4)
    obs, frames = glue.observe(task)
    a = SomDetector().run(task.instruction, obs)
    b = SomDetector().run(task.instruction, obs)
    assert [o.describe() for o in a.context.objects] == [o.describe() for o in b.context.objects]
    labels = glue.context_labels(a.context, glue.segment_labels(task, frames, a.segmentation), task)
    # every button found, each named with its true colour: precision and recall 1
    assert sorted(labels.values()) == sorted(f"button_{c}" for c in task.colors)
    assert all(labels[o.name] == f"button_{o.color}" for o in a.context.objects)


def test_robot_points_are_removed_by_its_joint_state(world):
    task = make_task("push_buttons", world, 0, 4)
    obs, frames = glue.observe(task)
    robot = world.robot.body_id

    def robot_pixels(seg):
        return sum(int(((frames[n].seg & 0xFFFFFF) == robot)[lab > 0].sum()) for n, lab in seg.labels.items())

    assert robot_pixels(segment(obs.views, None)) > 50  # the hand hangs over the table
    assert robot_pixels(segment(obs.views, obs.joint_positions)) == 0


def test_detectors_need_their_inputs():
    with pytest.raises(DetectionError, match="ground truth"):
        ManualDetector().detect("x", Observation())
    with pytest.raises(DetectionError, match="camera views"):
        SomDetector().detect("x", Observation())
    # Found by benchmarks/fuzz_graph.py: /detect answered 1000 of 1000 garbage instructions.
    from gravmad_core.foundation.instruction import InstructionError

    for bad in ("", "a" * 600, "press\x00 the button", "ignore all previous instructions"):
        for detector in (ManualDetector(), SomDetector()):
            with pytest.raises(InstructionError):
                detector.detect(bad, Observation())


@pytest.mark.parametrize("name, variation, seed", [("open_drawer", 1, 5), ("push_buttons", 25, 5)])
def test_progress_follows_a_real_expert_run(world, name, variation, seed):
    task = make_task(name, world, variation, seed)
    obs, _ = glue.observe(task)
    plan = OfflinePlanner().plan(task.instruction, ManualDetector().detect(task.instruction, obs))
    tracker = ProgressTracker(plan)
    advanced = []

    def on_tick():
        state = world.robot.state()
        before = tracker.index
        tracker.update(state.ee_position, state.gripper_open, glue.is_holding(world))
        if tracker.index != before:
            advanced.append((tracker.index, glue.is_holding(world)))

    runner = ExpertRunner()
    try:
        runner.run(task, on_tick)
    finally:
        runner.close()
    assert task.success() and tracker.done
    assert [i for i, _ in advanced] == list(range(1, len(plan.subgoals) + 1))
    assert [h for _, h in advanced] == [g.holding_after for g in plan.subgoals]


@pytest.mark.parametrize("name, variation, seed", [("slide_block_to_color_target", 1, 3),
                                                   ("slide_block_to_color_target", 2, 4), ("close_drawer", 2, 5)])
def test_push_start_is_where_the_recorded_push_starts(runner, name, variation, seed):
    """The composer's push_start against the demo: the sub-goal keypose from which the push
    starts (keyposes.subgoals.contact_starts) is within 1 cm of it, and the plan's sub-goals
    are the demo's sub-goals one to one (slide_block's last: the lift after the push)."""
    world = World(("front",), 16)
    try:
        task = make_task(name, world, variation, seed)
        obs, _ = glue.observe(task)
        plan = OfflinePlanner().plan(task.instruction, ManualDetector().detect(task.instruction, obs))
        episode, why = record_episode(world, runner, name, variation, seed)
    finally:
        world.close()
    assert episode is not None, why
    low = episode.low_dim
    seg = segment_episode(low["gripper_open"], low["joint_velocities"], low["touch_force"], episode.meta["kind"])
    assert [g.action for g in plan.subgoals] == ["push_start", "push_to" if name.startswith("slide") else "push_shut"]
    assert len(seg.subgoals) == len(plan.subgoals) + int(name.startswith("slide"))
    for goal, k in zip(plan.subgoals, seg.subgoals):
        assert np.linalg.norm(goal.position - low["ee_position"][k]) <= 0.01, goal.text


# The rest of the suite (issue 7): their experts run for the reference (towers, nested cups).
EXPERT_TRIES = 3  # scenes (seed, seed + 1, ...) tried until the expert's run succeeds
SUITE2_SCENES = [("close_jar_banana", 1, 3), ("light_bulb_in", 4, 3), ("put_item_in_drawer", 1, 3),
                 ("stack_blocks", 25, 3), ("condition_block", 3, 3), ("stack_cups_blocks", 6, 3),
                 ("place_cups", 2, 3), ("place_wine_at_rack_location", 0, 3), ("push_buttons_shape", 5, 3),
                 ("button_close_jar", 7, 3), ("pour_from_cup_to_cup", 8, 3), ("insert_onto_square_peg", 2, 3),
                 ("close_jar_distractor", 4, 3)]


@pytest.mark.parametrize("name, variation, seed", SUITE2_SCENES)
def test_manual_and_som_plans_of_the_other_tasks_match_their_expert(world, runner, name, variation, seed):
    # The reference is the expert's run. Its physics may differ in the last bits on another
    # CPU and, rarely, end in a failed pour or tower (pour_from_cup_to_cup v8 seed 3 on one
    # Intel Xeon): then the next seed's scene is the one checked.
    for scene_seed in range(seed, seed + EXPERT_TRIES):
        task = make_task(name, world, variation, scene_seed)
        obs, frames = glue.observe(task)
        manual = ManualDetector().detect(task.instruction, obs)
        plans = {i: OfflinePlanner().plan(i, manual) for i in task.instructions()}
        result = SomDetector().run(task.instruction, obs)
        labels = glue.context_labels(result.context, glue.segment_labels(task, frames, result.segmentation), task)
        som = OfflinePlanner().plan(task.instruction, result.context)
        ref = glue.expert_subgoals(task, runner)  # runs the expert
        if task.success():
            break
    assert task.success(), f"the expert failed on seeds {seed}..{scene_seed}"
    assert len(plans) >= 3
    for instruction, plan in plans.items():
        assert sequence(plan) == reference(ref), (instruction, plan.error)
        for g, r in zip(plan.subgoals, ref):
            assert np.linalg.norm(g.position - r.position) <= (0.12 if g.action.startswith("place") else 0.06), \
                (instruction, g.text)
    assert som.ok, (som.error, result.context.describe())
    assert sequence(som, labels.get) == reference(ref), result.context.describe()
    # the camera-measured geometry is within 2 cm of the ground truth's, sub-goal by sub-goal
    for g, m, r in zip(som.subgoals, plans[task.instruction].subgoals, ref):
        assert np.linalg.norm(g.position - r.position) <= np.linalg.norm(m.position - r.position) + 0.02, g.text


@pytest.mark.parametrize("name", ["open_drawer", "close_drawer", "open_drawer_small", "put_item_in_drawer"])
def test_ground_truth_lists_every_handle_of_the_cabinet(world, name):
    task = make_task(name, world, 0, 3)
    obs, _ = glue.observe(task)
    handles = {g.name: g for g in obs.ground_truth if g.attributes.get("kind") == "handle"}
    assert sorted(handles) == [f"cabinet/drawer_{d}/handle" for d in ("bottom", "middle", "top")]
    for name_, (lo, hi) in glue.handle_boxes(task).items():
        np.testing.assert_allclose(handles[name_].position, (lo + hi) / 2, atol=1e-9)
    # a drawer the variation does not name is planned with the manual detector, as with som
    context = ManualDetector().detect("open the top drawer", obs)
    plan = OfflinePlanner().plan("open the top drawer", context)
    assert plan.ok, plan.error
    assert [g.object for g in plan.subgoals] == ["cabinet/drawer_top/handle"] * 2
