"""Sub-goal keypose discovery: Algorithms 2-4 literally, the touch signal, and sub-goals
landing where a person expects them on recorded demos of the tasks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gravmad_core.keyposes import (
    SubgoalError, SubgoalParams, discover_keyposes, discover_subgoal_keyposes, gripper_change, segment_episode,
    touch_change, touch_signal,
)
from gravmad_core.keyposes.subgoals import PUSH_MIN_FRAMES, TOUCH_WINDOW, Segmentation, contact_starts
from sim_bridge.expert import ExpertRunner
from sim_bridge.recording import record_episode
from sim_bridge.world.world import World


def test_touch_signal_is_force_over_full_scale_averaged():
    force = np.zeros((12, 2))
    force[4:, 0] = 4.0  # a press: 4 N on one finger from frame 4
    force[8:, 1] = 80.0  # more than the motor force: clipped to 1
    s = touch_signal(force, full_scale=40.0, window=3)
    assert s.shape == (12, 2)
    np.testing.assert_allclose(s[:4], 0.0)
    np.testing.assert_allclose(s[4:7, 0], [0.1 / 3, 0.2 / 3, 0.1])  # ramps over the window, then flat
    np.testing.assert_allclose(s[6:, 0], 0.1)
    np.testing.assert_allclose(s[10:, 1], 1.0)
    np.testing.assert_allclose(touch_signal(np.full((3, 2), 20.0), 40.0, 5)[0], 0.5)  # short start window


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 8), st.lists(st.floats(0, 0.02), min_size=12, max_size=12), st.floats(0.001, 0.01))
def test_touch_change_is_algorithm_2(k_offset, values, delta):
    touch = np.column_stack([values, values[::-1]])
    k = 3 + k_offset
    expected = any(np.max(np.abs(touch[j] - touch[k])) > delta for j in range(max(0, k - 2), k))
    assert touch_change(touch, k, 2, delta) == expected


def test_touch_change_window_and_tolerance():
    touch = np.zeros((10, 2))
    touch[5:] = 0.1
    assert touch_change(touch, 6, 2, 0.005)  # frame 4 (no contact) is in the window
    assert not touch_change(touch, 7, 2, 0.005)  # frames 5, 6 equal frame 7
    assert not touch_change(touch + 0.004 * (np.arange(10) == 8)[:, None], 9, 2, 0.005)  # within delta
    assert touch_change(touch, 5, 2, 0.005)


def test_gripper_change_looks_back_threshold_frames():
    g = np.array([1, 1, 1, 0, 0, 0, 0, 0, 0], dtype=float)
    assert [gripper_change(g, k, 4) for k in range(9)] == [False, False, False, True, True, True, True, False, False]


def test_rule_by_kind_and_last_keypose_always_kept():
    g = np.array([1.0] * 5 + [0.0] * 15)
    touch = np.zeros((20, 2))
    touch[12:] = 0.1  # contact from frame 12
    keyposes = [5, 9, 13, 19]
    assert discover_subgoal_keyposes(keyposes, g, touch, "grasping") == [5, 13, 19]
    assert discover_subgoal_keyposes(keyposes, g, touch, "touch") == [13, 19]  # the gripper change is ignored
    assert discover_subgoal_keyposes([9, 13], g, touch, "touch") == [13]  # last once, not twice
    with pytest.raises(SubgoalError, match="kind"):
        discover_subgoal_keyposes(keyposes, g, touch, "pouring")
    with pytest.raises(SubgoalError, match="no keyposes"):
        discover_subgoal_keyposes([], g, touch, "touch")


def test_a_touch_tasks_contact_that_ends_before_the_next_keypose_makes_a_subgoal():
    """A steady push (its force flat on arrival, so Algorithm 2 misses it) whose contact is
    gone at the next keypose: its keypose is a sub-goal in a touch task, not in a grasping one."""
    touch = np.zeros((30, 2))
    touch[5:20, 0] = 0.011  # a slide_block push's friction, from well before the keypose at 15
    keyposes = [3, 15, 29]
    g = np.ones(30)
    assert discover_subgoal_keyposes(keyposes, g, touch, "touch") == [3, 15, 29]  # 3: the push starts there
    assert discover_subgoal_keyposes(keyposes, g, touch, "grasping") == [29]
    touch[20:, 0] = 0.011  # the contact goes on to the next keypose: no sub-goal at 15
    assert discover_subgoal_keyposes(keyposes, g, touch, "touch") == [3, 29]
    touch[:, 0] = 0.004  # within delta of zero all along: no contact
    assert discover_subgoal_keyposes(keyposes, g, touch, "touch") == [29]


def test_a_touch_tasks_push_start_is_a_subgoal_and_a_press_approach_is_not():
    """A push (slide_block's ~0.45 N friction from 3 frames after the keypose behind the block
    to the push end) makes its contactless start keypose a sub-goal; the approach above a
    button, whose press starts 4 frames before the press keypose (as measured), does not."""
    T = 40
    force = np.zeros((T, 2))
    force[13:26, 0] = 0.45  # push: keyposes 10 (behind the block), 25 (push end), 39 (lift)
    touch = touch_signal(force)
    assert contact_starts(touch, 10, 25) and not contact_starts(touch, 25, 39)
    assert discover_subgoal_keyposes([10, 25, 39], np.zeros(T), touch, "touch") == [10, 25, 39]
    assert discover_subgoal_keyposes([10, 25, 39], np.zeros(T), touch, "grasping") == [39]
    press = np.zeros((T, 2))
    press[21:, 0] = 3.8  # press: keyposes 10 (above the cap), 25 (pressed)
    touch = touch_signal(press)
    assert not contact_starts(touch, 10, 25)
    assert discover_subgoal_keyposes([10, 25], np.zeros(T), touch, "touch") == [25]


@pytest.mark.parametrize("frames", [PUSH_MIN_FRAMES - 1, PUSH_MIN_FRAMES])
def test_push_start_needs_push_min_frames_in_contact(frames):
    touch = np.zeros((30, 2))
    touch[21 - frames:21, 1] = 0.011
    assert contact_starts(touch, 5, 20) == (frames >= PUSH_MIN_FRAMES)
    touch[5] = 0.011  # in contact at the keypose already: not a start
    assert not contact_starts(touch, 5, 20)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 12))
def test_a_press_counts_iff_it_starts_within_the_window(gap):
    """A 3.8 N press starting `gap` frames before a keypose makes it a sub-goal iff gap <= window."""
    k, T = 20, 30
    force = np.zeros((T, 2))
    force[k - gap:, 0] = 3.8
    touch = touch_signal(force)
    subgoals = discover_subgoal_keyposes([k, T - 1], np.zeros(T), touch, "touch")
    assert (k in subgoals) == (gap <= TOUCH_WINDOW)


def test_segment_episode_rejects_bad_touch_data():
    g, qd = np.ones(10), np.zeros((10, 7))
    with pytest.raises(SubgoalError, match="no touch data"):
        segment_episode(g, qd, None, "touch")
    with pytest.raises(SubgoalError, match="NaN or inf"):
        segment_episode(g, qd, np.full((10, 2), np.nan), "touch")
    with pytest.raises(SubgoalError, match="lengths differ"):
        segment_episode(g, qd, np.zeros((9, 2)), "touch")
    with pytest.raises(SubgoalError, match="negative"):
        segment_episode(g, qd, -np.ones((10, 2)), "touch")
    with pytest.raises(ValueError, match="at least 1"):
        SubgoalParams(touch_window=0)


def test_no_keypose_at_the_start_pose():
    """A demo that starts at rest and ends with the gripper as it started: frame 1 is not a
    keypose (the reference code's i - 2 index wrapped to the last frame there)."""
    T = 40
    g = np.ones(T)
    g[15:30] = 0.0
    speed = np.concatenate([np.linspace(0, 1, 10), np.ones(20), np.linspace(1, 0, 10)])
    qd = np.repeat(speed[:, None], 7, axis=1) * 0.5
    keyposes = discover_keyposes(g, qd)
    assert 1 not in keyposes and keyposes[-1] == T - 1


def test_nearest_future_subgoal():
    seg = Segmentation(keyposes=[10, 20, 30, 40], subgoals=[20, 40], touch=np.zeros((41, 2)))
    assert seg.keyframes == [0, 10, 20, 30]
    assert [seg.subgoal_for(t) for t in seg.keyframes] == [20, 20, 40, 40]
    with pytest.raises(SubgoalError):
        seg.subgoal_for(40)


# -- recorded demos -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def demos():
    world, runner = World(("front",), 16), ExpertRunner()
    cases = {"push_buttons": 45, "meat_off_grill": 1, "open_drawer": 2, "slide_block_to_color_target": 0,
             "close_drawer": 1, "push_button_light": 3}
    out = {}
    try:
        for task, variation in cases.items():
            episode, why = record_episode(world, runner, task, variation, 0)
            assert episode is not None, why
            low = episode.low_dim
            out[task] = (low, segment_episode(low["gripper_open"], low["joint_velocities"], low["touch_force"],
                                              episode.meta["kind"]))
    finally:
        world.close()
        runner.close()
    return out


def _contact(low, k):
    return low["touch_force"][k].sum() > 0.1  # N (a slide_block push is ~0.45 N)


def test_push_buttons_one_subgoal_per_press(demos):
    for task, presses in (("push_buttons", 3), ("push_button_light", 1)):
        low, seg = demos[task]
        pressed = [k for k in seg.keyposes if _contact(low, k)]
        assert len(pressed) == presses
        assert seg.subgoals == pressed


def test_grasping_subgoals_are_grasp_and_release(demos):
    for task in ("meat_off_grill", "open_drawer"):
        low, seg = demos[task]
        g = low["gripper_open"]
        changes = [k for k in seg.keyposes if g[k] != g[k - 1]]
        assert len(changes) == 2 and g[changes[0]] == 0 and g[changes[1]] == 1  # grasp, then release
        assert changes[1] == seg.keyposes[-1]  # meat put down / drawer pulled: the release ends the demo
        assert seg.subgoals[0] == changes[0] and seg.subgoals[-1] == changes[1]
        # Any other sub-goal is a stop right next to a gripper change (the same pose).
        assert all(min(abs(k - c) for c in changes) <= 2 for k in seg.subgoals)


def test_push_tasks_start_and_end_their_push_at_a_subgoal(demos):
    low, seg = demos["close_drawer"]
    pushed = seg.keyposes[-1]
    assert _contact(low, pushed) and seg.subgoals[-1] == pushed
    start = seg.keyposes[-2]  # out in front of the handle: the push starts there
    assert not _contact(low, start) and seg.subgoals == [start, pushed]
    low, seg = demos["slide_block_to_color_target"]
    pushing = [k for k in seg.keyposes if _contact(low, k)]
    assert len(pushing) == 1 and seg.keyposes.index(pushing[0]) == len(seg.keyposes) - 2  # push end, then lift
    start = seg.keyposes[-3]  # down behind the block
    # the push start, the push end (its contact ends), the lift
    assert seg.subgoals == [start, pushing[0], seg.keyposes[-1]]
    assert all(not _contact(low, k) for k in seg.keyposes[:-2])
    assert not set(seg.keyposes[:-3]) & set(seg.subgoals)  # the approach above the block is no sub-goal
