"""The executor's core without ROS: point cloud -> box obstacles, keypose validation, planning."""

from __future__ import annotations

import numpy as np
import pytest

from gravmad_core.motion import HOME_Q, panda
from gravmad_core.motion.collision import CollisionChecker, Obstacle
from gravmad_core.motion.keypose import (DEPART_M, KeyposePlanner, LimitViolation, OutsideWorkspace, PlanningError,
                                        TargetRefused, check_target, check_trajectory)
from gravmad_core.motion.scene import (RobotShape, SceneConfig, ground_truth_scene, near_segment, scene_from_points,
                                       target_region, voxel_boxes)
from gravmad_core.motion.trajectory import JointTrajectory

DOWN = (1.0, 0.0, 0.0, 0.0)  # grasp target pointing straight down (hand z = -z)


def _box_surface(lo, hi, step=0.005) -> np.ndarray:
    """Points (N, 3) filling an axis-aligned box densely."""
    axes = [np.arange(a, b + 1e-9, step) for a, b in zip(lo, hi)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


@pytest.fixture(scope="module")
def robot_shape():
    shape = RobotShape()
    yield shape
    shape.close()


def test_voxel_boxes_merge_and_cover() -> None:
    block = _box_surface((0.40, -0.10, 0.02), (0.50, 0.10, 0.12))
    boxes = voxel_boxes(block, 0.02)
    assert 1 <= len(boxes) <= 4  # one solid block -> a few merged boxes, not ~300 cells
    lo = np.min([np.subtract(b.position, b.size) for b in boxes], axis=0)
    hi = np.max([np.add(b.position, b.size) for b in boxes], axis=0)
    assert np.all(lo <= block.min(axis=0) + 1e-9) and np.all(hi >= block.max(axis=0) - 1e-9)
    assert np.all(hi - lo <= np.ptp(block, axis=0) + 2 * 0.02 + 1e-9)  # at most a cell of padding
    assert voxel_boxes(np.full((5, 3), np.nan), 0.02) == []
    assert voxel_boxes(np.array([[5.0, 5.0, 5.0]]), 0.02) == []  # outside the workspace


def test_scene_from_points_drops_table_robot_and_target(robot_shape) -> None:
    robot_boxes = robot_shape.link_aabbs(HOME_Q, panda.FINGER_MAX)
    table = _box_surface((0.2, -0.4, 0.0), (0.8, 0.4, 0.0), 0.01)
    block = _box_surface((0.55, 0.15, 0.0), (0.65, 0.25, 0.1))
    arm = np.array([b.mean(axis=0) for b in robot_boxes])  # the centre of every link
    target = target_region(np.array([0.3, -0.2, 0.05]), np.array(DOWN))
    grasped = _box_surface((0.28, -0.22, 0.02), (0.32, -0.18, 0.08))
    obstacles = scene_from_points(np.vstack([table, block, arm, grasped, [[np.nan] * 3]]), robot_boxes, target)
    assert obstacles[0].name == "table" and len(obstacles) >= 2
    boxes = obstacles[1:]
    centres = np.array([b.position for b in boxes])
    assert np.all(np.linalg.norm(centres[:, :2] - [0.6, 0.2], axis=1) < 0.1)  # only the block remains
    assert not near_segment(centres, *target, radius=0.05).any()


def test_ground_truth_scene_keeps_table_and_far_obstacles_drops_target_and_touched() -> None:
    table = Obstacle("table", "box", (0.75, 0.8, 0.025), (0.45, 0.0, -0.025))
    handle = Obstacle("handle", "box", (0.01, 0.05, 0.01), (0.45, -0.2, 0.1))
    wall = Obstacle("wall", "box", (0.01, 0.3, 0.3), (0.7, 0.0, 0.3))
    checker = CollisionChecker()
    try:
        ee, _ = checker.fk(HOME_Q)
        # at the hand now (the arm rests against it), far from the target; a wide box just
        # beside the arm's bounding boxes but not touching it stays
        against = Obstacle("against", "box", (0.02, 0.02, 0.02), tuple(ee + [0.0, 0.0, 0.03]))
        beside = Obstacle("beside", "box", (0.3, 0.01, 0.3), tuple(ee + [0.0, 0.15, 0.0]))
        target = target_region(np.array([0.45, -0.2, 0.1]), np.array(DOWN))
        kept, touched = ground_truth_scene([table, handle, wall, against, beside], checker, HOME_Q, panda.FINGER_MAX,
                                           target)
        assert [o.name for o in kept] == ["table", "wall", "beside"]
        assert [o.name for o in touched] == ["against"]
        # a held object's support is dropped too: the block stands on it
        block = Obstacle("block", "box", (0.02, 0.02, 0.02), tuple(ee - [0.0, 0.0, 0.02]))
        support = Obstacle("support", "box", (0.05, 0.05, 0.01), tuple(ee - [0.0, 0.0, 0.05]))
        kept, touched = ground_truth_scene([table, support], checker, HOME_Q, panda.FINGER_MAX, target, held=[block])
        assert [o.name for o in kept] == ["table"]
        assert [o.name for o in touched] == ["support"]
    finally:
        checker.close()


@pytest.mark.parametrize("position, orientation, gripper, reason", [
    ((1.5, 0.0, 0.2), DOWN, 1.0, "outside the workspace"),
    ((0.4, 0.0, -0.5), DOWN, 1.0, "outside the workspace"),
    ((np.nan, 0.0, 0.2), DOWN, 1.0, "non-finite"),
    ((0.4, 0.0, 0.2), (np.inf, 0, 0, 1), 1.0, "non-finite"),
    ((0.4, 0.0, 0.2), (0.0, 0.0, 0.0, 0.0), 1.0, "not a unit quaternion"),
    ((0.4, 0.0, 0.2), (2.0, 0.0, 0.0, 0.0), 1.0, "not a unit quaternion"),
    ((0.4, 0.0, 0.2), DOWN, 1.5, "gripper"),
    ((0.4, 0.0), DOWN, 1.0, "needs 3 position"),
])
def test_check_target_refuses(position, orientation, gripper, reason) -> None:
    with pytest.raises(TargetRefused, match=reason) as refused:
        check_target(position, orientation, gripper)
    # The workspace is one of the limits the executor counts; the other refusals are not.
    assert isinstance(refused.value, OutsideWorkspace) == (reason == "outside the workspace")


def test_check_target_normalises_and_trajectory_limits() -> None:
    target = check_target((0.4, 0.0, 0.2), (1.02, 0.0, 0.0, 0.0), 0.0)
    assert np.linalg.norm(target.orientation) == pytest.approx(1.0)
    q = np.tile(HOME_Q, (3, 1))
    check_trajectory(JointTrajectory(np.arange(3.0), q, np.zeros_like(q)))
    q[1, 3] = -0.03  # inside the URDF's upper limit 0, past the Panda's -0.0698 rad
    with pytest.raises(LimitViolation, match="point 1: panda_joint4"):
        check_trajectory(JointTrajectory(np.arange(3.0), q, np.zeros_like(q)))


def test_keypose_planner_reaches_around_a_box() -> None:
    planner = KeyposePlanner()
    try:
        wall = Obstacle("wall", "box", (0.1, 0.02, 0.15), (0.45, 0.0, 0.15))
        target = check_target((0.45, -0.2, 0.1), DOWN, 1.0)
        trajectory = planner.plan(HOME_Q, panda.FINGER_MAX, target, [wall], seed=1)
        pos, _ = planner.checker.fk(trajectory.positions[-1])
        assert np.linalg.norm(pos - target.position) < 1e-3
        assert all(planner.checker.is_valid(q) for q in trajectory.positions)
    finally:
        planner.close()


def test_an_open_hand_backs_out_of_what_it_touches_before_moving_on() -> None:
    """A block just released between the open fingers is not swept along: the hand first backs
    out along its approach axis (up, for a hand pointing down), then plans around the block too;
    a plan that is not told what the hand touches goes sideways at once, through the block."""
    planner = KeyposePlanner()
    try:
        ee, quat = planner.checker.fk(HOME_Q)
        table = Obstacle("table", "box", (0.75, 0.8, 0.025), (0.45, 0.0, -0.025))
        block = Obstacle("block", "box", (0.036, 0.036, 0.01), tuple(ee))
        target = check_target(ee + [0.0, 0.2, 0.0], quat, 1.0)
        scene = ground_truth_scene([table, block], planner.checker, HOME_Q, panda.FINGER_MAX,
                                   target_region(target.position, target.orientation))
        assert [o.name for o in scene.touched] == ["block"]

        def first_sideways_z(trajectory: JointTrajectory) -> float:
            for q in trajectory.positions:
                pos, _ = planner.checker.fk(q)
                if np.linalg.norm(pos[:2] - ee[:2]) > 0.01:
                    return float(pos[2])
            raise AssertionError("the hand never left")

        departing = planner.plan(HOME_Q, panda.FINGER_MAX, target, scene.obstacles, seed=0, touched=scene.touched)
        assert first_sideways_z(departing) > ee[2] + DEPART_M - 0.005
        out = next(i for i, q in enumerate(departing.positions) if planner.checker.fk(q)[0][2] > ee[2] + DEPART_M - 0.005)
        planner.checker.set_obstacles([table, block])
        assert all(planner.checker.is_valid(q) for q in departing.positions[out:])  # clear of the block once out
        pos, _ = planner.checker.fk(departing.positions[-1])
        assert np.linalg.norm(pos - target.position) < 1e-3

        straight = planner.plan(HOME_Q, panda.FINGER_MAX, target, scene.obstacles, seed=0)
        assert first_sideways_z(straight) < ee[2] + DEPART_M / 2
    finally:
        planner.close()


def test_a_methods_own_joint_path_is_followed_only_where_it_is_free() -> None:
    planner = KeyposePlanner()
    try:
        goal = np.asarray(HOME_Q) + np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        path = np.linspace(HOME_Q, goal, 7)
        trajectory = planner.follow_path(np.asarray(HOME_Q), panda.FINGER_MAX, path, [])
        assert np.allclose(trajectory.positions[0], HOME_Q) and np.allclose(trajectory.positions[-1], goal)
        assert np.allclose(trajectory.positions[:, 1:], np.asarray(HOME_Q)[1:])  # along the path: only joint 1 turns
        middle, _ = planner.checker.fk(0.5 * (path[2] + path[3]))
        ball = Obstacle("ball", "sphere", (0.03,), middle)
        with pytest.raises(PlanningError, match="collides between its configurations 1 and 2"):
            planner.follow_path(np.asarray(HOME_Q), panda.FINGER_MAX, path, [ball])
        # A keypose that is a contact: what the goal configuration touches is allowed on the last
        # segment only, so the same ball there is reached, and the same ball midway is not.
        coarse = np.linspace(HOME_Q, goal, 3)
        at_goal = Obstacle("ball", "sphere", (0.04,), planner.checker.fk(goal)[0])
        planner.checker.set_obstacles([at_goal])
        planner.checker.set_gripper(panda.FINGER_MAX)
        assert "ball" in planner.checker.touching(goal)  # the keypose is a contact
        trajectory = planner.follow_path(np.asarray(HOME_Q), panda.FINGER_MAX, coarse, [at_goal])
        assert np.allclose(trajectory.positions[-1], goal)
        midway = Obstacle("ball", "sphere", (0.04,), planner.checker.fk(coarse[1])[0])
        with pytest.raises(PlanningError, match="collides between its configurations 0 and 1"):
            planner.follow_path(np.asarray(HOME_Q), panda.FINGER_MAX, coarse, [midway])
        # A path leaves the contact the last keypose made: what the start touches is allowed on the
        # first segment only, so a path back into it later is refused.
        at_start = Obstacle("ball", "sphere", (0.04,), planner.checker.fk(np.asarray(HOME_Q))[0])
        trajectory = planner.follow_path(np.asarray(HOME_Q), panda.FINGER_MAX, coarse, [at_start])
        assert np.allclose(trajectory.positions[-1], goal)
        away = np.asarray(HOME_Q) - np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        with pytest.raises(PlanningError, match="collides between its configurations 1 and 2"):
            planner.follow_path(np.asarray(HOME_Q), panda.FINGER_MAX, np.stack([HOME_Q, goal, HOME_Q, away]), [at_start])
        with pytest.raises(PlanningError, match="starts 0.200 rad from the arm"):
            planner.follow_path(np.asarray(HOME_Q) + 0.2, panda.FINGER_MAX, path, [])
        with pytest.raises(PlanningError, match="finite"):
            planner.follow_path(np.asarray(HOME_Q), panda.FINGER_MAX, np.full((4, 7), np.nan), [])
    finally:
        planner.close()
