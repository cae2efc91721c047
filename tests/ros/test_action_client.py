"""gravmad_nodes.action_client over real DDS: a response that arrives before its request's future
is registered (rclpy#1123) is kept, not dropped."""

from __future__ import annotations

import time

import pytest
from rclpy.action import ActionClient as RclpyActionClient
from rclpy.action import ActionServer
from ros_helpers import wait_for

from gravmad_interfaces.action import ExecuteKeypose
from gravmad_nodes.action_client import ActionClient


class SlowToRegister:
    """An rcl action client handle that waits after sending each request, as a preempted thread
    does between sending and registering the future: the server's answer arrives meanwhile."""

    def __init__(self, handle, delay_s: float) -> None:
        self._handle = handle
        self._delay_s = delay_s

    def __getattr__(self, name: str):
        return getattr(self._handle, name)

    def send_goal_request(self, request) -> int:
        sequence_number = self._handle.send_goal_request(request)
        time.sleep(self._delay_s)
        return sequence_number


def _execute(goal_handle) -> ExecuteKeypose.Result:
    goal_handle.abort()
    return ExecuteKeypose.Result(message="done at once")


@pytest.mark.parametrize("client_class, answered", [(ActionClient, True), (RclpyActionClient, False)])
def test_a_goal_response_before_its_future_is_registered_is_kept(graph, client_class, answered) -> None:
    ActionServer(graph.node("server"), ExecuteKeypose, "slow_to_register", execute_callback=_execute)
    client = client_class(graph.node("client"), ExecuteKeypose, "slow_to_register")
    assert client.wait_for_server(timeout_sec=20.0)
    client._client_handle = SlowToRegister(client._client_handle, delay_s=1.0)
    future = client.send_goal_async(ExecuteKeypose.Goal())
    if answered:
        wait_for(future.done, 10.0, "the goal response")
        assert future.result().accepted
    else:  # rclpy's own drops it: the bug this client exists for (if this fails, rclpy fixed it)
        time.sleep(3.0)
        assert not future.done()
