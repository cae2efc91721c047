"""Simulated time: the sim bridge publishes /clock, and the waits on the world count it.

A bridge five times slower than real time (a loaded machine) is waited for: a keypose with a
gripper change succeeds where its arrival and gripper timeouts in wall seconds would have run
out. A bridge on demand (real_time_factor 0) plays a motion out faster than its duration and
keeps real time at rest. A simulator that stops stepping ends a goal as "the simulator stalled"
within the wall-clock guard, and the arm holds.
"""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from ros_helpers import call, get_result, wait_for, wait_future
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg

from gravmad_core.motion import panda
from gravmad_interfaces.action import ExecuteKeypose
from gravmad_interfaces.srv import ResetTask
from gravmad_nodes.action_client import ActionClient
from gravmad_nodes.bringup import parse_args
from gravmad_nodes.executor_node import ExecutorNode
from gravmad_nodes.inputs import InputTimeout, JointInput
from gravmad_nodes.world_time import WorldStalled, WorldTimer
from gravmad_core.motion.trajectory import JointTrajectory
from gravmad_nodes.conversions import joint_arrays, trajectory_to_msg
from sim_bridge import bridge_node
from sim_bridge.bridge_node import CONTROL_DT_NS, FAST_PUBLISH_S, SHORT_OF_TARGET_S, SimBridgeNode
from sim_bridge.tasks.base import top_down
from sim_bridge.world.world import CONTROL_DT

SIM_TIME = Parameter("use_sim_time", value=True)


class FakeClock:
    """A clock whose reading (ns) the test sets."""

    def __init__(self, ns: int = 0) -> None:
        self.ns = ns

    def now(self) -> SimpleNamespace:
        return SimpleNamespace(nanoseconds=self.ns)


def test_the_timer_counts_only_the_clock_running_forward() -> None:
    clock = FakeClock(0)  # use_sim_time before the first /clock reads 0
    timer = WorldTimer(clock, stall_timeout_s=0.2)
    clock.ns = 5_000_000_000  # the first /clock: the start, not 5 s gone
    assert timer.elapsed() == 0.0
    clock.ns += 1_500_000_000
    assert timer.elapsed() == pytest.approx(1.5)
    clock.ns = 50_000_000  # a restarted bridge starts again near 0: no time gone, none owed
    assert timer.elapsed() == pytest.approx(1.5)
    clock.ns += 250_000_000
    assert timer.elapsed() == pytest.approx(1.75)
    time.sleep(0.3)  # the clock stands still for longer than the guard
    with pytest.raises(WorldStalled, match="the simulator stalled: its clock has not advanced"):
        timer.elapsed()
    with pytest.raises(WorldStalled, match="no /clock message yet"):
        idle = WorldTimer(FakeClock(0), stall_timeout_s=0.1)
        time.sleep(0.2)
        idle.elapsed()


def test_an_input_wait_counts_the_clock_and_names_a_stall(graph) -> None:
    node = graph.add(rclpy.create_node("inputs_under_sim_time", context=graph.context, parameter_overrides=[SIM_TIME]))
    joints = JointInput(node, lambda *a, **k: None)
    clock_pub = graph.node("fake_clock").create_publisher(ClockMsg, "/clock", 10)
    running = threading.Event()
    running.set()
    sim_ns = [1_000_000_000]

    def publish_clock() -> None:  # 0.2x real time, as a loaded machine's simulator: 20 ms a 0.1 s
        while running.is_set():
            sim_ns[0] += 20_000_000
            clock_pub.publish(ClockMsg(clock=Time(nanoseconds=sim_ns[0]).to_msg()))
            time.sleep(0.1)

    thread = threading.Thread(target=publish_clock, daemon=True)
    thread.start()
    try:
        wait_for(lambda: node.get_clock().now().nanoseconds > 0, 10.0, "the fake /clock")
        t0 = time.monotonic()
        with pytest.raises(InputTimeout, match="within 0.3 s"):  # no joint states at all
            joints.wait(time.monotonic(), timeout=0.3, stall_timeout_s=5.0)
        assert time.monotonic() - t0 > 1.0, "0.3 s of simulated time took 1.5 s of wall time"
    finally:
        running.clear()
        thread.join()
    t0 = time.monotonic()
    with pytest.raises(InputTimeout, match="the simulator stalled: its clock has not advanced .* joint states"):
        joints.wait(time.monotonic(), timeout=0.3, stall_timeout_s=1.0)
    assert 0.9 < time.monotonic() - t0 < 3.0


def test_bringup_puts_every_node_but_the_bridge_on_simulated_time() -> None:
    for graph_name in ("sim", "arm"):
        params = parse_args(["--graph", graph_name, "-p", "executor:use_sim_time:=false"]).params
        assert "use_sim_time:=true" not in params["sim_bridge"]  # the bridge is the clock
        for node in set(params) - {"sim_bridge"}:
            assert params[node][0] == "use_sim_time:=true", (graph_name, node, params[node])
        assert params["executor"][-1] == "use_sim_time:=false"  # a -p comes later and wins
    real = parse_args(["--graph", "real"]).params  # a real robot keeps the system time
    assert not any("use_sim_time:=true" in p for p in real.values()), real


def test_the_bridge_clock_stamps_everything_and_a_reset_does_not_set_it_back(graph) -> None:
    graph.add(SimBridgeNode(context=graph.context, parameter_overrides=[
        Parameter("real_time_factor", value=4.0), Parameter("camera_rate_hz", value=0.5)]))
    probe = graph.node("probe")
    clocks: list[int] = []
    stamps: list[int] = []
    probe.create_subscription(ClockMsg, "/clock", lambda m: clocks.append(Time.from_msg(m.clock).nanoseconds), 100)
    probe.create_subscription(JointState, "/joint_states",
                              lambda m: stamps.append(Time.from_msg(m.header.stamp).nanoseconds), 100)
    wait_for(lambda: len(clocks) > 5 and stamps, 20.0, "/clock and joint states")
    reset = probe.create_client(ResetTask, "/sim_bridge/reset_task")
    assert call(reset, ResetTask.Request(task="open_drawer"), 30.0, "the reset").success
    n = len(clocks)
    wait_for(lambda: len(clocks) > n + 5, 20.0, "/clock after the reset")
    tick_ns = round(CONTROL_DT * 1e9)
    assert clocks[0] > 0 and all(b > a for a, b in zip(clocks, clocks[1:])), "the clock went back"
    # One stamp per tick, the tick's simulated time, the same as the clock's.
    assert all(t % tick_ns == 0 for t in clocks + stamps) and stamps[-1] <= clocks[-1] + tick_ns


def _goal(position, gripper_open: float) -> ExecuteKeypose.Goal:
    goal = ExecuteKeypose.Goal()
    p, q = goal.target.pose.position, goal.target.pose.orientation
    p.x, p.y, p.z = position
    q.x, q.y, q.z, q.w = top_down()
    goal.target.gripper_open = gripper_open
    return goal


def _arm(graph, real_time_factor: float, **executor_params):
    """An empty scene's bridge at ``real_time_factor`` and an executor on its /clock (table only)."""
    bridge = graph.add(SimBridgeNode(context=graph.context, parameter_overrides=[
        Parameter("real_time_factor", value=real_time_factor), Parameter("camera_rate_hz", value=0.5),
        Parameter("publish_obstacles", value=False), Parameter("publish_ground_truth", value=False)]))
    executor = graph.add(ExecutorNode(context=graph.context, parameter_overrides=[
        SIM_TIME, Parameter("scene_source", value="none"),
        *(Parameter(k, value=v) for k, v in executor_params.items())]))
    probe = graph.node("probe")
    joints: list[np.ndarray] = []
    probe.create_subscription(JointState, "/joint_states",
                              lambda m: joints.append(joint_arrays(m, panda.ARM_JOINT_NAMES)[0]), qos_profile_sensor_data)
    action = ActionClient(probe, ExecuteKeypose, "execute_keypose")
    wait_for(lambda: action.server_is_ready() and joints and executor.get_clock().now().nanoseconds > 0, 30.0,
             "the executor, joint states and /clock")
    return bridge, action, joints


def test_a_slow_simulation_is_waited_for(graph) -> None:
    arrival_s, gripper_s = 0.5, 1.0  # simulated seconds; five times as many wall seconds pass
    bridge, action, _ = _arm(graph, 0.2, arrival_timeout_s=arrival_s, gripper_timeout_s=gripper_s)
    ticks = bridge._tick_count
    handle = wait_future(action.send_goal_async(_goal((0.45, -0.1, 0.3), gripper_open=0.0)), 10.0, "acceptance")
    result = get_result(handle, 90.0, "the result").result
    world_s = (bridge._tick_count - ticks) * CONTROL_DT
    assert result.success, result.message
    width = np.mean(joint_arrays(result.final_state, panda.FINGER_JOINT_NAMES)[0])
    assert width < 0.005, f"the gripper did not close: {width} m per finger"
    # The motion and the gripper took longer on the wall clock than the whole goal took in the
    # world plus both timeouts: measured in wall seconds, a timeout would have ended the goal.
    assert result.execution_time_s > world_s + arrival_s + gripper_s, (result.execution_time_s, world_s)


def test_on_demand_the_world_steps_fast_while_the_arm_moves_and_in_real_time_at_rest(graph) -> None:
    bridge, action, _ = _arm(graph, 0.0)
    frames: list[int] = []
    graph.node("frames").create_subscription(PoseStamped, "/camera/pose",
                                             lambda m: frames.append(Time.from_msg(m.header.stamp).nanoseconds),
                                             qos_profile_sensor_data)
    time.sleep(0.5)  # the subscription matched
    ticks = bridge._tick_count
    handle = wait_future(action.send_goal_async(_goal((0.45, -0.1, 0.3), gripper_open=0.0)), 10.0, "acceptance")
    result = get_result(handle, 90.0, "the result").result
    world_s = (bridge._tick_count - ticks) * CONTROL_DT
    assert result.success, result.message
    # A control tick's physics costs about a millisecond against its 50 ms: the motion and the
    # gripper took less wall time than the world time they filled.
    assert result.execution_time_s < world_s, (result.execution_time_s, world_s)
    wait_for(lambda: bridge._moving_ticks == 0 and bridge._rest_frames is not None, 10.0, "the world at rest")
    # At rest the render goes out again at the camera rate (camera_rate_hz 0.5: once in two seconds).
    ticks, t0, n = bridge._tick_count, time.monotonic(), len(frames)
    time.sleep(2.1)
    ticks, seen = bridge._tick_count - ticks, frames[n:]
    assert ticks * CONTROL_DT <= time.monotonic() - t0 + CONTROL_DT, "faster than real time at rest"
    assert len(set(seen)) == len(seen), seen
    assert ticks >= 10 and len(seen) <= 2, (len(seen), ticks)


def test_on_demand_a_moving_world_renders_at_a_gap_of_simulated_time_from_when_it_began_to_move(graph,
                                                                                               monkeypatch) -> None:
    """Nodes wait for a fresh frame in simulated time: while the world steps fast, frames must come
    often enough in it (at the rate in wall time only, seconds of simulated time passed without
    one, and the policy's frame wait ran out). The render at rest shows the world until it moves:
    none is made as a motion begins, however long the world rested before. A gap of 0.5 s, shorter
    than the motion (MOVING_FRAME_GAP_S is about as long as a keypose's)."""
    gap_s = 0.5
    monkeypatch.setattr(bridge_node, "MOVING_FRAME_GAP_S", gap_s)
    bridge, action, _ = _arm(graph, 0.0)
    bridge.set_parameters([Parameter("camera_rate_hz", value=5.0)])
    stamps: list[int] = []
    graph.node("frames").create_subscription(PoseStamped, "/camera/pose",
                                             lambda m: stamps.append(Time.from_msg(m.header.stamp).nanoseconds),
                                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT))
    wait_for(lambda: bridge._moving_ticks == 0 and bridge._rest_frames is not None, 10.0, "the world at rest")
    time.sleep(gap_s + 0.5)  # at rest for longer than the gap (real time at rest)
    renders: list[tuple[int, bool]] = []  # (tick, the world moving)
    wakes: list[int] = []
    render, wake = bridge.world.render, bridge._wake
    bridge.world.render = lambda *a: (renders.append((bridge._tick_count, bridge._moving_ticks > 0)), render(*a))[1]
    bridge._wake = lambda: (wakes.append(bridge._tick_count), wake())[1]
    handle = wait_future(action.send_goal_async(_goal((0.45, 0.2, 0.25), gripper_open=0.0)), 10.0, "acceptance")
    assert get_result(handle, 90.0, "the result").result.success
    wait_for(lambda: bridge._moving_ticks == 0 and bridge._rest_frames is not None, 10.0, "the world at rest")
    moving = [tick for tick, is_moving in renders if is_moving]
    rested = next(tick for tick, is_moving in renders if not is_moving and tick > max(moving, default=0))
    assert moving, (renders, wakes)  # the motion lasts longer than the gap
    gaps = np.diff([wakes[0], *moving, rested]) * CONTROL_DT  # from when the world began to move to its rest
    assert gaps[0] >= gap_s - 1e-9 and gaps.max() <= gap_s + 1e-9, (gaps, renders, wakes)
    wait_for(lambda: {t * CONTROL_DT_NS for t in moving} <= set(stamps), 10.0, "the renders on the topic")


def test_on_demand_the_world_sleeps_at_rest_and_publishes_sparsely_while_it_moves(graph, monkeypatch) -> None:
    """The bridge driven call by call (not spun), on a wall clock of the test's that 3 ms pass on at
    every reading: while the arm moves, /clock and the joint state go out at most every
    FAST_PUBLISH_S but with a render, and at once in the call the trajectory ends in; at rest the
    clock ticks on and nothing is simulated; a reset wakes the world."""
    wall = [0.0]

    def monotonic() -> float:
        wall[0] += 0.003
        return wall[0]

    monkeypatch.setattr(bridge_node, "time", SimpleNamespace(monotonic=monotonic))
    bridge = SimBridgeNode(context=graph.context, parameter_overrides=[
        Parameter("real_time_factor", value=0.0), Parameter("publish_obstacles", value=False),
        Parameter("publish_ground_truth", value=False)])
    published: list[tuple[float, int]] = []  # (wall s, tick) of each /clock and joint state
    with_frames: set[int] = set()  # the ticks frames went out at
    publish_state, publish_frames = bridge._publish_state, bridge._publish_frames
    bridge._publish_state = lambda joints=True: (published.append((wall[0], bridge._tick_count)),
                                                 publish_state(joints))[1]
    bridge._publish_frames = lambda *a, **k: (with_frames.add(bridge._tick_count), publish_frames(*a, **k))[1]
    try:
        for _ in range(20):  # the empty scene settles from its reset, then sleeps
            bridge.on_demand_tick()
        assert bridge._moving_ticks == 0
        q = bridge.world.robot.state().joint_positions
        trajectory = JointTrajectory(np.array([0.0, 3.0]), np.vstack([q, q + 0.3]), np.zeros((2, panda.ARM_DOF)))
        bridge.on_arm_command(trajectory_to_msg(trajectory, panda.ARM_JOINT_NAMES))
        start, n = bridge._tick_count, len(published)
        end = None
        while bridge._moving_ticks > 0:
            following = bridge._trajectory is not None
            bridge.on_demand_tick()
            if following and bridge._trajectory is None:
                end = bridge._tick_count  # the tick the trajectory ended in
        during = published[n:]
        sparse = [(t, t0) for (t, tick), (t0, _) in zip(during[1:], during) if tick < end and tick not in with_frames]
        assert (end - start) * CONTROL_DT >= 3.0 and len(sparse) >= 3, (during, end)
        assert min(t - t0 for t, t0 in sparse) >= FAST_PUBLISH_S, (during, with_frames)
        assert end in [tick for _, tick in during], (during, end)
        world_time, ticks = bridge.world.time, bridge._tick_count
        for _ in range(5):
            bridge.on_demand_tick()
        assert bridge._tick_count == ticks + 5 and bridge.world.time == world_time  # the clock runs, the world sleeps
        bridge._reset("", 0, 0)
        assert bridge._moving_ticks > 0
        bridge.on_demand_tick()
        assert bridge.world.time > 0.0
    finally:
        bridge.destroy_node()


def test_on_demand_an_arm_short_of_its_commanded_end_steps_fast(graph) -> None:
    """An arm that stopped short of its trajectory's end (a hand pressed on a shut drawer) keeps the
    world stepping fast for SHORT_OF_TARGET_S, not in real time: the executor's arrival wait, in
    simulated time, then runs out in less wall time than it counts; then the world rests again."""
    bridge, _, _ = _arm(graph, 0.0)
    wait_for(lambda: bridge._moving_ticks == 0, 10.0, "the world at rest")
    started: list[tuple[int, float]] = []  # (tick, wall s)

    def short_of_target() -> None:  # on the bridge's thread: the arm holds still, 0.2 rad short
        timer.cancel()
        q = bridge.world.robot.state().joint_positions
        bridge._arm_target = (q + 0.2, bridge._tick_count + round(SHORT_OF_TARGET_S / CONTROL_DT))
        bridge._wake()
        started.append((bridge._tick_count, time.monotonic()))

    timer = bridge.create_timer(0.01, short_of_target)
    wait_for(lambda: started, 10.0, "the arm short of its target")
    wait_for(lambda: bridge._moving_ticks == 0, 30.0, "the world at rest again")
    world_s, wall_s = (bridge._tick_count - started[0][0]) * CONTROL_DT, time.monotonic() - started[0][1]
    assert world_s >= SHORT_OF_TARGET_S - CONTROL_DT and wall_s < world_s / 2, (world_s, wall_s)
    assert bridge._arm_target is None


def test_on_demand_the_first_tick_at_rest_comes_with_the_render(graph) -> None:
    """The world that came to rest takes its first tick at rest with the render (soon, not a control
    period later): the executor, waiting for the fingers to stay still over two states, has the
    second one at once, and the render is stamped at or after it. A render follows every motion,
    also one that began and ended within one call of the bridge (the gripper's: the render from
    before it was kept and sent again, stamped after it)."""
    bridge, action, _ = _arm(graph, 0.0)
    rests: list[int] = []  # the ticks the world came to rest at
    renders: list[int] = []
    reset, render = bridge._rest_timer.reset, bridge.world.render
    bridge._rest_timer.reset = lambda: (rests.append(bridge._tick_count), reset())[1]
    bridge.world.render = lambda *a: (renders.append(bridge._tick_count), render(*a))[1]
    handle = wait_future(action.send_goal_async(_goal((0.45, -0.1, 0.3), gripper_open=0.0)), 10.0, "acceptance")
    result = get_result(handle, 90.0, "the result").result
    assert result.success, result.message
    wait_for(lambda: bridge._moving_ticks == 0 and bridge._rest_frames is not None, 10.0, "the world at rest")
    assert rests and renders[-1] == rests[-1] + 1, (rests, renders)
    assert Time.from_msg(result.final_state.header.stamp).nanoseconds <= renders[-1] * CONTROL_DT_NS


def test_the_final_state_is_stamped_as_measured_not_with_the_clock_at_the_end(graph) -> None:
    """A world of the test's own: /clock, and the arm at the trajectory's end in a joint state stamped
    before the clock the executor reads when it answers (a sensor's measurement arrives after its
    time). The final state carries the measurement's stamp: the render of the world at rest, stamped
    at the tick the world came to rest, is then a frame at or after it."""
    executor = graph.add(ExecutorNode(context=graph.context, parameter_overrides=[
        SIM_TIME, Parameter("scene_source", value="none")]))
    world = graph.node("world")
    clock_pub = world.create_publisher(ClockMsg, "/clock", 10)
    joint_pub = world.create_publisher(JointState, "/joint_states", 10)
    commands: list[JointTrajectoryMsg] = []
    world.create_subscription(JointTrajectoryMsg, "/panda_arm_controller/joint_trajectory", commands.append, 10)
    action = ActionClient(world, ExecuteKeypose, "execute_keypose")
    names = [*panda.ARM_JOINT_NAMES, *panda.FINGER_JOINT_NAMES]

    def publish(q_arm, stamp_ns: int) -> None:
        msg = JointState(name=names, position=[*map(float, q_arm), panda.FINGER_MAX, panda.FINGER_MAX],
                         velocity=[0.0] * len(names))
        msg.header.stamp = Time(nanoseconds=stamp_ns).to_msg()
        joint_pub.publish(msg)

    def clock_to(ns: int) -> None:
        clock_pub.publish(ClockMsg(clock=Time(nanoseconds=ns).to_msg()))
        wait_for(lambda: executor.get_clock().now().nanoseconds >= ns, 10.0, "the executor's clock")

    now = 1_000_000_000
    clock_to(now)
    publish(panda.HOME_Q, now)
    wait_for(action.server_is_ready, 10.0, "the executor")
    handle = wait_future(action.send_goal_async(_goal((0.45, -0.1, 0.3), gripper_open=1.0)), 10.0, "acceptance")
    wait_for(lambda: commands, 10.0, "the arm command")
    end = commands[-1].points[-1]
    arrived = now + round((end.time_from_start.sec + end.time_from_start.nanosec * 1e-9 + CONTROL_DT) * 1e9)
    clock_to(arrived + 10 * CONTROL_DT_NS)  # the clock runs ahead of the last measurement
    publish(end.positions, arrived)
    result = get_result(handle, 30.0, "the result").result
    assert result.success, result.message
    assert Time.from_msg(result.final_state.header.stamp).nanoseconds == arrived


def test_a_stalled_simulator_ends_the_goal_as_such_and_the_arm_holds(graph) -> None:
    stall_s = 1.0
    bridge, action, joints = _arm(graph, 1.0, stall_timeout_s=stall_s)
    (tick,) = bridge.timers  # the simulator's stepping
    moving = threading.Event()
    handle = wait_future(action.send_goal_async(
        _goal((0.55, 0.2, 0.45), gripper_open=1.0),
        feedback_callback=lambda f: f.feedback.stage == "moving" and moving.set()), 10.0, "acceptance")
    wait_for(moving.is_set, 30.0, "the motion")
    time.sleep(0.3)
    tick.cancel()  # the simulator freezes mid-motion: its clock stands still
    stalled = time.monotonic()
    result = get_result(handle, 10.0, "the result").result
    assert not result.success
    assert result.message.startswith("the simulator stalled: its clock has not advanced"), result.message
    assert "while the arm moved" in result.message
    # The guard counts from the clock's last step, up to a tick before the freeze.
    assert stall_s - 0.2 <= time.monotonic() - stalled < stall_s + 3.0
    # The executor told the arm to hold: when the simulator resumes, it does not finish the motion.
    q_stalled = joints[-1].copy()
    tick.reset()
    n = len(joints)
    wait_for(lambda: len(joints) > n + 10, 10.0, "joint states after the resume")
    assert np.max(np.abs(joints[-1] - q_stalled)) < 0.02, "the arm went on after the stall"
    # A goal while the simulator stands still: the wait for a fresh joint state names the stall.
    tick.cancel()
    handle = wait_future(action.send_goal_async(_goal((0.45, -0.1, 0.3), gripper_open=1.0)), 10.0, "acceptance")
    result = get_result(handle, 10.0, "the result").result
    assert not result.success and result.message.startswith("the simulator stalled"), result.message
