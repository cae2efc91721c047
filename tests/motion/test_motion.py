"""Tests of gravmad_core.motion: URDF, collision checking, IK, planning, time parameterisation."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet
import pytest
from scipy.spatial.transform import Rotation

from gravmad_core.motion import (
    ACCELERATION_LIMITS,
    HOME_Q,
    JOINT_LOWER,
    JOINT_UPPER,
    VELOCITY_LIMITS,
    CollisionChecker,
    LimitViolation,
    MotionPlanner,
    Obstacle,
    PlannerConfig,
    PlanningError,
    check_limits,
    panda_urdf_path,
    time_parameterize,
)
from gravmad_core.motion.keypose import TargetRefused, check_trajectory
from gravmad_core.motion.planner import LINEAR_SPLITS

TABLE = Obstacle("table", "box", (0.6, 0.6, 0.02), (0.4, 0.0, -0.025))
# A thin wall in front of the robot, between the two configurations below.
WALL = Obstacle("wall", "box", (0.15, 0.02, 0.3), (0.45, 0.0, 0.3))
Q_LEFT = HOME_Q + np.array([0.9, 0, 0, 0, 0, 0, 0])
Q_RIGHT = HOME_Q + np.array([-0.9, 0, 0, 0, 0, 0, 0])
# The Franka Panda datasheet's limits, rad and rad/s (pybullet_data's URDF is wider).
DATASHEET_Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
DATASHEET_Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
DATASHEET_DQ_MAX = [2.175] * 4 + [2.61] * 3


@pytest.fixture(scope="module")
def checker() -> Iterator[CollisionChecker]:
    with CollisionChecker() as c:
        yield c


@pytest.fixture
def scene(checker: CollisionChecker) -> Iterator[CollisionChecker]:
    """The shared checker with table and wall, no held object, fingers open."""
    checker.detach()
    checker.set_gripper(0.04)
    checker.set_obstacles([TABLE, WALL])
    yield checker
    checker.detach()
    checker.set_obstacles([])


def _dense_states(path: np.ndarray, step: float = 0.005) -> np.ndarray:
    """Every state along the path's straight segments, at most ``step`` rad apart."""
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(out)


def test_urdf_uses_collision_meshes_and_loads() -> None:
    path = panda_urdf_path()
    assert path == panda_urdf_path()
    with open(path, encoding="utf-8") as f:
        text = f.read()
    assert "meshes/visual" not in text
    assert "package://" not in text
    cid = pybullet.connect(pybullet.DIRECT)
    try:
        robot = pybullet.loadURDF(path, useFixedBase=True, physicsClientId=cid)
        assert pybullet.getNumJoints(robot, physicsClientId=cid) == 12
        # Visual shapes come from the collision meshes.
        files = {v[4].decode() for v in pybullet.getVisualShapeData(robot, physicsClientId=cid)}
        assert files and all("meshes/collision" in f for f in files if f)
    finally:
        pybullet.disconnect(physicsClientId=cid)


def test_the_limits_are_the_panda_datasheets_in_the_urdf_and_the_physics_too() -> None:
    np.testing.assert_array_equal(JOINT_LOWER, DATASHEET_Q_MIN)
    np.testing.assert_array_equal(JOINT_UPPER, DATASHEET_Q_MAX)
    np.testing.assert_array_equal(VELOCITY_LIMITS, DATASHEET_DQ_MAX)
    assert np.all((JOINT_LOWER < HOME_Q) & (HOME_Q < JOINT_UPPER))
    cid = pybullet.connect(pybullet.DIRECT)
    try:
        robot = pybullet.loadURDF(panda_urdf_path(), useFixedBase=True, physicsClientId=cid)
        info = [pybullet.getJointInfo(robot, j, physicsClientId=cid) for j in range(7)]
        np.testing.assert_allclose([i[8] for i in info], DATASHEET_Q_MIN)
        np.testing.assert_allclose([i[9] for i in info], DATASHEET_Q_MAX)
        np.testing.assert_allclose([i[11] for i in info], DATASHEET_DQ_MAX)
        # Driven past joints 4 and 6's limits (targets inside pybullet_data's URDF), the simulated
        # arm stops at the Panda's.
        for j, q in enumerate(HOME_Q):
            pybullet.resetJointState(robot, j, float(q), physicsClientId=cid)
        target = HOME_Q.copy()
        target[3], target[5] = -0.01, -0.08
        pybullet.setJointMotorControlArray(robot, list(range(7)), pybullet.POSITION_CONTROL,
                                           targetPositions=target.tolist(), forces=[i[10] for i in info],
                                           positionGains=[0.3] * 7, physicsClientId=cid)
        for _ in range(1200):
            pybullet.stepSimulation(physicsClientId=cid)
        q = np.array([s[0] for s in pybullet.getJointStates(robot, range(7), physicsClientId=cid)])
        assert q[3] < DATASHEET_Q_MAX[3] + 2e-3 and q[5] > DATASHEET_Q_MIN[5] - 2e-3, q
    finally:
        pybullet.disconnect(cid)


def test_check_limits_refuses_what_a_panda_refuses(checker: CollisionChecker) -> None:
    """Points past the datasheet's joint limits (inside pybullet_data's URDF) and segments over
    its velocity limits are refused; a planned, timed trajectory passes; bad arrays are no limit
    violation but a clear error."""
    planned = time_parameterize(MotionPlanner(checker).plan_joints(HOME_Q, Q_LEFT, seed=0))
    check_limits(planned.times, planned.positions)
    check_trajectory(planned)
    at_limit = np.array([JOINT_LOWER, JOINT_UPPER])
    check_limits(np.array([0.0, 60.0]), at_limit)
    for joint, value in ((3, -0.03), (5, -0.05)):
        q = HOME_Q.copy()
        q[joint] = value
        with pytest.raises(LimitViolation, match=f"point 1: panda_joint{joint + 1} = {value:.4f} rad outside"):
            check_limits(np.array([0.0, 3.0]), np.array([HOME_Q, q]))
        with pytest.raises(LimitViolation):
            check_trajectory(type(planned)(np.array([0.0, 3.0]), np.array([HOME_Q, q]), np.zeros((2, 7))))
    fast = HOME_Q + np.array([1.1 * VELOCITY_LIMITS[0] * 0.05, 0, 0, 0, 0, 0, 0])
    with pytest.raises(LimitViolation, match="segment 0 moves panda_joint1 at 2.39. rad/s, over the Panda.s limit 2.175"):
        check_limits(np.array([0.0, 0.05]), np.array([HOME_Q, fast]))
    with pytest.raises(ValueError, match="finite") as e:
        check_limits(np.array([0.0]), np.array([HOME_Q + np.nan]))
    assert not isinstance(e.value, LimitViolation)
    with pytest.raises(TargetRefused, match="finite"):
        check_trajectory(type(planned)(np.zeros(1), np.zeros((1, 3)), np.zeros((1, 3))))


def test_obstacle_validates_sizes() -> None:
    assert Obstacle("s", "sphere", np.array([0.1]), np.zeros(3)).size == (0.1,)
    with pytest.raises(ValueError):
        Obstacle("c", "cylinder", (0.1,), (0, 0, 0))
    with pytest.raises(ValueError):
        Obstacle("b", "box", (0.1, 0.1, 0.0), (0, 0, 0))


def test_fk_ik_round_trip(checker: CollisionChecker) -> None:
    checker.set_obstacles([])
    rng = np.random.default_rng(3)
    poses = []
    while len(poses) < 12:
        q = rng.uniform(JOINT_LOWER, JOINT_UPPER)
        if checker.is_valid(q):
            poses.append(checker.fk(q))
    solved = 0
    for pos, quat in poses:
        solutions = checker.ik(pos, quat, rng, n_seeds=8)
        solved += bool(solutions)
        for q in solutions:
            assert np.all(q >= JOINT_LOWER) and np.all(q <= JOINT_UPPER)
            assert checker.is_valid(q)
            p, r = checker.fk(q)
            assert np.linalg.norm(p - pos) < 1e-3
            assert (Rotation.from_quat(r) * Rotation.from_quat(quat).inv()).magnitude() < 0.01
    assert solved >= 10


def test_ik_sorted_by_distance_to_hint(checker: CollisionChecker) -> None:
    checker.set_obstacles([])
    pos, quat = checker.fk(HOME_Q)
    solutions = checker.ik(pos, quat, np.random.default_rng(0), n_seeds=8, q_hint=HOME_Q)
    assert solutions
    distances = [np.linalg.norm(q - HOME_Q) for q in solutions]
    assert distances == sorted(distances)
    assert distances[0] < 1e-2


def test_is_valid(checker: CollisionChecker) -> None:
    checker.set_obstacles([])
    assert checker.is_valid(HOME_Q)
    hand_pos, _ = checker.fk(HOME_Q)
    box = Obstacle("box", "box", (0.03, 0.03, 0.03), tuple(hand_pos + [0.0, 0.0, 0.08]))
    checker.set_obstacles([box])
    assert not checker.is_valid(HOME_Q)
    assert "box" in checker.why_invalid(HOME_Q)
    assert checker.is_valid(HOME_Q, allowed=("box",))
    outside = HOME_Q.copy()
    outside[3] = -0.03  # inside the URDF's 0 rad, past the Panda's -0.0698 rad
    assert "outside" in checker.why_invalid(outside, allowed=("box",))
    checker.set_obstacles([])


def test_replacing_the_obstacles_again_and_again_holds_memory_and_checks_the_new_ones() -> None:
    """The point-cloud executor replaces a few hundred voxel boxes each keypose: with a body
    created and removed per obstacle, PyBullet kept 3.6 kB each (an executor grew 0.3 MB an
    episode); reused bodies cost nothing, and only the current obstacles are checked."""
    def rss_mb() -> float:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * 4096 / 1e6

    with CollisionChecker() as c:
        hand, _ = c.fk(HOME_Q)
        blocking = Obstacle("voxel_0", "box", (0.03, 0.03, 0.03), tuple(hand + [0.0, 0.0, 0.08]))
        away = [Obstacle(f"voxel_{i}", "box", (0.03, 0.03, 0.03), (0.6, -0.3 + 0.06 * i, 0.05)) for i in range(10)]
        c.set_obstacles(away)
        before = rss_mb()
        for _ in range(2000):  # 20000 bodies with removal: +72 MB
            c.set_obstacles(away)
        assert rss_mb() - before < 10.0
        assert c.is_valid(HOME_Q)
        c.set_obstacles([blocking])  # an idle body takes the new pose
        assert "voxel_0" in c.why_invalid(HOME_Q)
        c.set_obstacles(away)
        assert c.is_valid(HOME_Q) and c.obstacle_names == {o.name for o in away}


def test_plan_joints_around_wall_is_valid_and_deterministic(scene: CollisionChecker) -> None:
    planner = MotionPlanner(scene)
    assert scene.is_valid(Q_LEFT) and scene.is_valid(Q_RIGHT)
    assert not scene.is_valid(0.5 * (Q_LEFT + Q_RIGHT))  # the straight line is blocked

    path_a = planner.plan_joints(Q_LEFT, Q_RIGHT, seed=0)
    assert np.array_equal(path_a[0], Q_LEFT) and np.array_equal(path_a[-1], Q_RIGHT)
    assert all(scene.is_valid(q) for q in _dense_states(path_a))

    planner.plan_joints(Q_RIGHT, HOME_Q + np.array([-0.5, 0.3, 0, 0, 0, 0, 0]), seed=5)
    path_a_again = planner.plan_joints(Q_LEFT, Q_RIGHT, seed=0)
    assert path_a.tobytes() == path_a_again.tobytes()


def test_plan_joints_straight_line_fast_path(scene: CollisionChecker) -> None:
    planner = MotionPlanner(scene, PlannerConfig(interpolate_step_rad=0.0))
    goal = Q_LEFT + np.array([0.2, 0, 0, 0, 0, 0, 0])
    path = planner.plan_joints(Q_LEFT, goal, seed=0)
    assert np.array_equal(path, np.array([Q_LEFT, goal]))


def test_plan_joints_goal_in_collision_raises(scene: CollisionChecker) -> None:
    planner = MotionPlanner(scene)
    q_in_wall = HOME_Q + np.array([0.0, 0.3, 0, 0, 0, 0, 0])
    assert not scene.is_valid(q_in_wall)
    with pytest.raises(PlanningError, match=r"goal configuration is invalid: .*'wall'"):
        planner.plan_joints(Q_LEFT, q_in_wall, seed=0)


def test_plan_pose_reaches_pose(scene: CollisionChecker) -> None:
    planner = MotionPlanner(scene)
    pos, quat = scene.fk(Q_RIGHT)
    path = planner.plan_pose(Q_LEFT, pos, quat, seed=1)
    p, r = scene.fk(path[-1])
    assert np.linalg.norm(p - pos) < 1e-3
    assert (Rotation.from_quat(r) * Rotation.from_quat(quat).inv()).magnitude() < 0.01
    assert all(scene.is_valid(q) for q in _dense_states(path))


TOP_DOWN = np.array([1.0, 0.0, 0.0, 0.0])  # xyzw: the gripper pointing down
TABLE_TOP_Z = TABLE.position[2] + TABLE.size[2]


def test_plan_pose_lifts_a_goal_that_only_the_table_blocks(scene: CollisionChecker) -> None:
    low = np.array([0.45, -0.25, TABLE_TOP_Z + 0.003])  # the fingertips inside the table
    with pytest.raises(PlanningError, match="no collision-free IK"):
        MotionPlanner(scene, PlannerConfig(floor_lift_m=0)).plan_pose(Q_RIGHT, low, TOP_DOWN, seed=1)
    path = MotionPlanner(scene).plan_pose(Q_RIGHT, low, TOP_DOWN, seed=1)
    p, r = scene.fk(path[-1])
    assert np.linalg.norm(p[:2] - low[:2]) < 1e-3 and low[2] < p[2] <= low[2] + PlannerConfig.floor_lift_m + 1e-3
    assert (Rotation.from_quat(r) * Rotation.from_quat(TOP_DOWN).inv()).magnitude() < 0.01
    assert all(scene.is_valid(q) for q in _dense_states(path))
    # The lowest height that clears the table: one lift step lower does not.
    lower = np.array([*p[:2], p[2] - PlannerConfig.floor_lift_step_m])
    assert not scene.ik(lower, TOP_DOWN, np.random.default_rng(0), 32, q_hint=Q_RIGHT)


def test_plan_pose_lifts_a_goal_that_only_the_held_object_blocks(scene: CollisionChecker) -> None:
    """A held box set down 2 mm above a plate (inside the 5 mm margin) is released from just
    above instead of not at all; the arm alone could reach the pose."""
    plate = Obstacle("plate", "box", (0.06, 0.06, 0.01), (0.45, -0.25, 0.01))
    scene.set_obstacles([TABLE, WALL, plate])
    above = np.array([0.45, -0.25, 0.2])
    q_hold = MotionPlanner(scene).plan_pose(Q_RIGHT, above, TOP_DOWN, seed=1)[-1]
    scene.attach(Obstacle("box", "box", (0.02, 0.02, 0.02), tuple(above - [0.0, 0.0, 0.03])), q_hold)
    low = np.array([0.45, -0.25, 0.02 + 0.002 + 0.05])  # the box's bottom 2 mm above the plate's top
    with pytest.raises(PlanningError, match="no collision-free IK"):
        MotionPlanner(scene, PlannerConfig(floor_lift_m=0)).plan_pose(q_hold, low, TOP_DOWN, seed=1)
    path = MotionPlanner(scene).plan_pose(q_hold, low, TOP_DOWN, seed=1)
    p, _ = scene.fk(path[-1])
    assert np.linalg.norm(p[:2] - low[:2]) < 1e-3 and low[2] < p[2] <= low[2] + PlannerConfig.floor_lift_m + 1e-3
    assert all(scene.is_valid(q) for q in _dense_states(path))


def test_plan_pose_lifts_nothing_but_off_the_floor(scene: CollisionChecker) -> None:
    in_the_wall = np.array([0.45, 0.0, 0.2])
    with pytest.raises(PlanningError, match="no collision-free IK"):
        MotionPlanner(scene).plan_pose(Q_RIGHT, in_the_wall, TOP_DOWN, seed=1)
    low = np.array([0.45, -0.25, TABLE_TOP_Z + 0.003])
    deep = np.array([0.45, -0.25, TABLE_TOP_Z - 0.05])  # farther below the table than the lift reaches
    with pytest.raises(PlanningError, match="no collision-free IK"):
        MotionPlanner(scene).plan_pose(Q_RIGHT, deep, TOP_DOWN, seed=1)
    # Allowed to touch the table, the goal is kept where it was asked.
    path = MotionPlanner(scene).plan_pose(Q_RIGHT, low, TOP_DOWN, seed=1, allowed=("table",))
    assert np.linalg.norm(scene.fk(path[-1])[0] - low) < 1e-3
    with pytest.raises(ValueError, match="floor_lift_m"):
        PlannerConfig(floor_lift_m=float("inf"))


def test_plan_linear_descent_is_straight(checker: CollisionChecker) -> None:
    checker.set_obstacles([TABLE])
    planner = MotionPlanner(checker)
    p0, quat0 = checker.fk(HOME_Q)
    target = p0 + np.array([0.0, 0.0, -0.1])
    path = planner.plan_linear(HOME_Q, target, quat0)
    assert np.array_equal(path[0], HOME_Q)
    rot0 = Rotation.from_quat(quat0)
    for q in _dense_states(path, step=0.002):
        p, r = checker.fk(q)
        assert np.linalg.norm(p[:2] - p0[:2]) < 2e-3  # on the vertical line
        assert target[2] - 1e-3 < p[2] < p0[2] + 1e-3
        assert (Rotation.from_quat(r) * rot0.inv()).magnitude() < 0.01
    assert np.linalg.norm(checker.fk(path[-1])[0] - target) < 1e-3
    with pytest.raises(PlanningError, match="linear move step"):
        planner.plan_linear(HOME_Q, p0 + np.array([0.0, 0.0, -0.6]), quat0)  # through the table
    checker.set_obstacles([])


def test_plan_linear_halves_steps_over_the_jump_limit(checker: CollisionChecker) -> None:
    """A step over the joint-jump limit is halved (up to LINEAR_SPLITS times) rather than
    refused; a limit no halving can meet still refuses the move."""
    checker.set_obstacles([])
    p0, quat0 = checker.fk(HOME_Q)
    target = p0 + np.array([0.0, 0.0, -0.05])
    steps = MotionPlanner(checker).plan_linear(HOME_Q, target, quat0)
    typical = float(np.max(np.abs(np.diff(steps, axis=0))))
    limit = 0.6 * typical  # the largest steps are over it, their halves under it
    path = MotionPlanner(checker, PlannerConfig(linear_max_jump_rad=limit)).plan_linear(HOME_Q, target, quat0)
    assert len(path) > len(steps)
    assert np.max(np.abs(np.diff(path, axis=0))) <= limit
    assert np.linalg.norm(checker.fk(path[-1])[0] - target) < 1e-3
    tight = PlannerConfig(linear_max_jump_rad=typical / 2 ** (LINEAR_SPLITS + 2))
    with pytest.raises(PlanningError, match="joint jump"):
        MotionPlanner(checker, tight).plan_linear(HOME_Q, target, quat0)


def test_time_parameterize_respects_limits(scene: CollisionChecker) -> None:
    path = MotionPlanner(scene).plan_joints(Q_LEFT, Q_RIGHT, seed=0)
    rng = np.random.default_rng(0)
    curve = HOME_Q + np.cumsum(rng.normal(0.0, 0.02, (80, 7)), axis=0)
    dt = 0.05
    for p, scale in ((path, 1.0), (path, 0.4), (curve, 1.0), (path[[0, -1]], 1.0)):
        traj = time_parameterize(p, dt=dt, velocity_scale=scale)
        assert np.allclose(np.diff(traj.times), dt)
        assert np.array_equal(traj.positions[0], p[0]) and np.array_equal(traj.positions[-1], p[-1])
        assert not traj.velocities[0].any() and not traj.velocities[-1].any()
        vel = np.abs(np.diff(traj.positions, axis=0)) / dt
        acc = np.abs(np.diff(traj.positions, 2, axis=0)) / dt**2
        assert np.all(vel <= VELOCITY_LIMITS * scale * (1 + 1e-6))
        assert np.all(acc <= ACCELERATION_LIMITS * (1 + 1e-6))
        assert np.all(np.abs(traj.velocities) <= VELOCITY_LIMITS * scale * (1 + 1e-6))
        assert np.array_equal(traj.sample(-1.0), p[0])
        assert np.array_equal(traj.sample(traj.duration + 1.0), p[-1])
    single = time_parameterize(HOME_Q[None, :])
    assert single.duration == 0.0 and np.array_equal(single.sample(0.3), HOME_Q)


def test_attached_box_collides(checker: CollisionChecker) -> None:
    pos, quat = checker.fk(HOME_Q)
    # A block whose top is 9 cm below the grasp point: clear of the fingers, not of a held box
    # reaching 10 cm below it.
    block = Obstacle("block", "box", (0.05, 0.05, 0.02), tuple(pos - [0.0, 0.0, 0.11]))
    checker.set_obstacles([block])
    assert checker.is_valid(HOME_Q)
    held = Obstacle("held", "box", (0.02, 0.02, 0.06), tuple(pos - [0.0, 0.0, 0.04]), tuple(quat))
    checker.attach(held, HOME_Q)
    try:
        assert not checker.is_valid(HOME_Q)
        assert "held" in checker.why_invalid(HOME_Q)
        assert checker.is_valid(HOME_Q, allowed=("block",))
        lifted = checker.ik(pos + [0.0, 0.0, 0.1], quat, None, n_seeds=1, q_hint=HOME_Q)
        assert lifted and checker.is_valid(lifted[0])  # the box moves with the hand
    finally:
        checker.detach()
        checker.set_obstacles([])
    assert checker.is_valid(HOME_Q)


def test_a_held_box_lifted_off_may_touch_its_support_and_nothing_else(checker: CollisionChecker) -> None:
    pos, quat = checker.fk(HOME_Q)
    held = Obstacle("held", "box", (0.02, 0.02, 0.02), tuple(pos - [0.0, 0.0, 0.02]), tuple(quat))
    support = Obstacle("support", "box", (0.05, 0.05, 0.01), tuple(pos - [0.0, 0.0, 0.05]))  # under the box
    beside = Obstacle("beside", "box", (0.01, 0.01, 0.01), tuple(pos + [0.0, 0.1, -0.02]))  # 8 cm from it
    checker.set_obstacles([support, beside])
    try:
        checker.attach(held, HOME_Q)
        assert "support" in checker.why_invalid(HOME_Q)
        assert checker.touching(HOME_Q) == {"support"}
        checker.attach(held, HOME_Q, lifted_off=True)
        assert checker.is_valid(HOME_Q)
        # only what it touched when it was taken is exempt: an obstacle it touches later counts
        later = Obstacle("later", "box", (0.01, 0.01, 0.01), tuple(pos - [0.0, 0.0, 0.05]))
        checker.set_obstacles([beside, later])
        assert "held object 'held'" in checker.why_invalid(HOME_Q) and "later" in checker.why_invalid(HOME_Q)
        checker.detach()
        assert checker.touching(HOME_Q) == set()  # the hand alone touches neither
    finally:
        checker.detach()
        checker.set_obstacles([])
