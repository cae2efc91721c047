"""The in-process episode ports on a real task: after a keypose that closes the gripper, a
grasp is judged once the fingers have settled, as the graph's executor judges it."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from gravmad_core.foundation.detector import ManualDetector
from gravmad_core.model.inference import PredictedKeypose
from sim_bridge.evaluation import FINGER_STILL_M, SimPorts
from sim_bridge.tasks import make_task
from sim_bridge.world.world import World


@pytest.fixture(scope="module")
def world():
    w = World(("front",), image_size=64)
    yield w
    w.close()


def _keypose(waypoint, close: bool) -> PredictedKeypose:
    return PredictedKeypose(np.array(waypoint.position), np.array(waypoint.orientation), 0.0 if close else 1.0)


def test_a_handle_gripped_by_a_closing_keypose_counts_as_held(world, runner) -> None:
    # A drawer handle is 1.5 cm thick: one control period after the close command the fingers
    # are still 11 mm out each and touch nothing yet.
    task = make_task("open_drawer", world, 0, 3)
    ports = SimPorts(task, runner, ManualDetector())
    approach, grasp = itertools.islice(task.expert(), 2)
    assert ports.execute(_keypose(approach, close=False)).reached
    moved = ports.execute(_keypose(grasp, close=True))
    assert moved.reached and moved.gripper_open == 0.0
    assert moved.holding, world.robot.state().finger_positions
    before = world.robot.state().finger_positions
    world.tick()
    assert np.max(np.abs(world.robot.state().finger_positions - before)) < FINGER_STILL_M  # settled


def test_a_close_on_nothing_is_no_hold(world, runner) -> None:
    task = make_task("open_drawer", world, 0, 3)
    ports = SimPorts(task, runner, ManualDetector())
    approach = next(iter(task.expert()))
    moved = ports.execute(_keypose(approach, close=True))  # 10 cm in front of the handle
    assert moved.reached and not moved.holding
    assert np.max(world.robot.state().finger_positions) < 0.001
