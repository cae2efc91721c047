"""The simulated world: cameras, depth, point clouds, obstacles, the robot."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from gravmad_core.motion import panda
from gravmad_core.motion.trajectory import JointTrajectory
from sim_bridge.tasks import TASKS, make_task
from sim_bridge.world.world import World


@pytest.fixture(scope="module")
def world():
    w = World(("front", "left_shoulder", "right_shoulder", "wrist"), image_size=128)
    yield w
    w.close()


def test_depth_matches_ray_casts(world):
    make_task("push_buttons", world, 40, 3)  # every body collides, so rays can hit it
    for name, frame in world.render().items():
        points = frame.points()
        eye = frame.T_base_cam[:3, 3]
        rng = np.random.default_rng(0)
        rows, cols = np.nonzero(frame.depth > 0)
        pick = rng.choice(len(rows), 20, replace=False)
        for r, c in zip(rows[pick], cols[pick]):
            target = eye + 3.0 * (points[r, c] - eye) / np.linalg.norm(points[r, c] - eye)
            hit = p.rayTest(eye.tolist(), target.tolist(), physicsClientId=world.client)[0]
            assert hit[0] >= 0, name
            # Depth is sampled at pixel centres: allow the footprint of one pixel.
            assert np.linalg.norm(np.asarray(hit[3]) - points[r, c]) < 0.01, name


def test_segmentation_and_projection_agree(world):
    task = make_task("slide_block_to_color_target", world, 1, 5)
    frame = world.render(["front"])["front"]
    block = world.body("block")
    mask = (frame.seg & 0xFFFFFF) == block
    assert mask.sum() > 20
    centre = np.append(task.block_xy(), 0.025)
    cam = np.linalg.inv(frame.T_base_cam) @ np.append(centre, 1.0)
    u, v, w = frame.K @ cam[:3]
    row, col = np.argwhere(mask).mean(axis=0)
    assert abs(u / w - col) < 4 and abs(v / w - row) < 4


def test_camera_frames_follow_rep103(world):
    make_task("push_buttons", world, 0, 0)
    for name, frame in world.render().items():
        R = frame.T_base_cam[:3, :3]
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-6) and np.isclose(np.linalg.det(R), 1.0)
        assert frame.rgb.shape == (128, 128, 3) and frame.rgb.dtype == np.uint8
        assert frame.depth.dtype == np.float32
    # The optical z axis of the front camera looks back towards the robot (-x).
    assert world.render(["front"])["front"].T_base_cam[0, 2] < -0.5


def test_obstacles_cover_every_task_body(world):
    for name in TASKS:
        make_task(name, world, 0, 0)
        names = {world.owner(o.name).split("/")[0] for o in world.obstacles()}
        assert "table" in names
        assert names <= set(world.names.values())


def test_gripper_closes_and_reports_touch(world):
    make_task("meat_off_grill", world, 0, 0)
    world.robot.command_gripper(False)
    for _ in range(10):
        world.tick()
    state = world.robot.state()
    assert state.finger_positions.max() < 0.005
    assert np.all(state.touch_force == 0.0)  # nothing between the fingers


def test_tasks_start_inside_the_pandas_limits_and_the_world_refuses_what_a_panda_refuses(world):
    for name in TASKS:
        make_task(name, world, 0, 0)
        q = world.robot.state().joint_positions
        assert np.all((panda.JOINT_LOWER <= q) & (q <= panda.JOINT_UPPER)), (name, q)
    q0, t0, refused = world.robot.state().joint_positions, world.time, world.limit_refusals
    for joint, value in ((3, -0.03), (5, -0.05)):  # inside pybullet_data's URDF limits, past the Panda's
        goal = q0.copy()
        goal[joint] = value
        with pytest.raises(panda.LimitViolation, match=f"panda_joint{joint + 1}"):
            world.follow(JointTrajectory(np.array([0.0, 4.0]), np.array([q0, goal]), np.zeros((2, 7))))
    assert world.limit_refusals == refused + 2 and world.time == t0  # counted, and nothing moved
    goal = q0 + np.array([0.2, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    world.follow(JointTrajectory(np.array([0.0, 1.0]), np.array([q0, goal]), np.zeros((2, 7))), settle_ticks=20)
    assert np.max(np.abs(world.robot.state().joint_positions - goal)) < 0.02
    assert world.limit_refusals == refused + 2
