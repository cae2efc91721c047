"""VoxPoser as a policy port: the greedy search through the composed cost map, its waypoints
and gripper map, bad input, and an episode through `gravmad-sim eval`'s loop."""

from __future__ import annotations

import numpy as np
import pytest

from gravmad_core.episode import RobotState
from gravmad_core.foundation.context import SubGoal
from gravmad_core.gravmap.config import GravMapError
from gravmad_core.methods import VoxPoserPolicy, describe_system, is_method, load_system, system_name
from gravmad_core.methods.voxposer import greedy_path, smooth

DOWN = np.array([1.0, 0.0, 0.0, 0.0])  # the hand pointing down


def table_scene() -> np.ndarray:
    x, y = np.meshgrid(np.linspace(0.2, 0.8, 61), np.linspace(-0.4, 0.4, 81), indexing="ij")
    return np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)


def grasp(position, before=1.0, at=0.0) -> SubGoal:
    return SubGoal(np.asarray(position, float), before, at, "grasp the block", "block", None, "grasp", True)


def test_the_greedy_search_goes_around_what_costs_and_ends_at_the_target() -> None:
    u, v, w = np.ogrid[:20, :20, :20]
    distance = np.sqrt((u - 15.0) ** 2 + (v - 10.0) ** 2 + (w - 10.0) ** 2) / 20
    hill = 3.0 * np.exp(-((u - 8.0) ** 2 + (v - 10.0) ** 2 + (w - 10.0) ** 2) / 8.0)  # a smoothed obstacle
    cost = distance + hill
    path = greedy_path(cost, np.array([2, 10, 10]), np.array([15, 10, 10]), max_steps=200)
    assert path[0].tolist() == [2, 10, 10] and path[-1].tolist() == [15, 10, 10]
    assert np.all(np.abs(np.diff(path, axis=0)) <= 1)  # neighbour to neighbour, never stuck
    assert np.linalg.norm(path - [8, 10, 10], axis=1).min() > 2  # around the obstacle's core, not through it
    # A local minimum short of the target: the target is appended (the motion planner checks the move).
    pit = np.ones((20, 20, 20))
    pit[5, 5, 5] = 0.0
    stuck = greedy_path(pit, np.array([4, 5, 5]), np.array([15, 15, 15]), max_steps=200)
    assert stuck[-2].tolist() == [5, 5, 5] and stuck[-1].tolist() == [15, 15, 15]


def test_smoothing_keeps_the_ends_and_short_paths() -> None:
    path = np.array([[0, 0, 0], [1, 1, 0], [2, 1, 0], [3, 2, 0], [4, 2, 0], [5, 3, 0], [6, 3, 0]])
    out = smooth(path, 9)
    assert out[0].tolist() == [0, 0, 0] and out[-1].tolist() == [6, 3, 0]
    assert smooth(path[:3], 9).tolist() == path[:3].tolist()


def test_waypoints_lead_to_the_sub_goal_with_the_gripper_map_s_openness() -> None:
    policy = VoxPoserPolicy()
    goal = grasp((0.6, 0.1, 0.05))
    robot = RobotState(np.array([0.3, -0.1, 0.3]), DOWN, 1.0)
    scene = table_scene()
    seen = []
    for _ in range(10):
        keypose = policy.waypoint(scene, robot, goal)
        seen.append(keypose)
        robot = RobotState(keypose.position, robot.ee_quat_xyzw, keypose.gripper_open)
        if np.linalg.norm(keypose.position - goal.position) < 0.01:
            break
    first = np.linalg.norm(seen[0].position - np.array([0.3, -0.1, 0.3]))
    assert 0.10 <= first <= 0.16  # one waypoint spacing along the path, not the whole way
    assert len(seen) >= 3
    assert np.linalg.norm(seen[-1].position - goal.position) < 0.01  # the target's voxel (1 cm)
    assert [k.gripper_open for k in seen[:-1]] == [1.0] * (len(seen) - 1) and seen[-1].gripper_open == 0.0
    assert all(np.array_equal(k.quat_xyzw, DOWN) for k in seen)  # no rotation map: the hand keeps its turn
    # Deterministic: the same observation gives the same waypoint.
    again = VoxPoserPolicy().waypoint(scene, RobotState(np.array([0.3, -0.1, 0.3]), DOWN, 1.0), goal)
    np.testing.assert_array_equal(again.position, seen[0].position)


def test_bad_input_is_a_clear_error() -> None:
    policy, robot = VoxPoserPolicy(), RobotState(np.array([0.3, 0.0, 0.3]), DOWN, 1.0)
    with pytest.raises(GravMapError, match="workspace"):
        policy.waypoint(table_scene(), robot, grasp((2.0, 0.0, 0.05)))
    with pytest.raises(GravMapError, match="no finite point"):
        policy.waypoint(np.full((10, 3), np.nan), robot, grasp((0.6, 0.0, 0.05)))


def test_a_method_name_is_a_system_beside_checkpoint_folders(tmp_path) -> None:
    assert is_method("voxposer") and system_name("voxposer") == "voxposer"
    assert isinstance(load_system("voxposer"), VoxPoserPolicy)
    assert describe_system("voxposer")["method"]["name"] == "voxposer"
    (tmp_path / "voxposer").mkdir()
    (tmp_path / "voxposer" / "config.json").write_text("{}")
    assert not is_method(tmp_path / "voxposer")  # a checkpoint folder of that name is a folder
    with pytest.raises(ValueError, match="no checkpoint here"):
        load_system(tmp_path / "nothing")


def test_voxposer_runs_through_the_evaluation_beside_checkpoints(tmp_path) -> None:
    from sim_bridge.evaluation import EvalSettings, evaluate

    report = evaluate(["voxposer"], EvalSettings(("push_button_light",), episodes=1, seeds=1), tmp_path)
    (episode,) = report["models"]["voxposer"]["episodes"]
    assert episode["steps"] >= 2 and episode["reason"]  # it moved the arm waypoint by waypoint and ended with a reason
    header = (tmp_path / "journal.jsonl").read_text().splitlines()[0]
    assert '"method"' in header and '"waypoint_spacing_m"' in header  # a resume must run the same settings
