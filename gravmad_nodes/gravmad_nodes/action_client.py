"""The action client every node, test and benchmark of this project uses.

rclpy 7.1.6's ActionClient sends a goal, cancel or result request and only then registers the
future that its response completes (rclpy#1123). An executor thread that takes the response in
between drops it ("Ignoring unexpected goal response"), and the caller waits for an answer that
came: on a loaded CI machine an episode goal was accepted and its client timed out. Here a
response is handled only once no request is half sent."""

from __future__ import annotations

import threading
from typing import Any

from rclpy.action import ActionClient as _RclpyActionClient


class ActionClient(_RclpyActionClient):
    """rclpy's ActionClient whose responses wait for the request being sent to be registered."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._sending = threading.Lock()

    def send_goal_async(self, goal, feedback_callback=None, goal_uuid=None):
        with self._sending:
            return super().send_goal_async(goal, feedback_callback, goal_uuid)

    def _cancel_goal_async(self, goal_handle):
        with self._sending:
            return super()._cancel_goal_async(goal_handle)

    def _get_result_async(self, goal_handle):
        with self._sending:
            return super()._get_result_async(goal_handle)

    async def execute(self, taken_data):
        with self._sending:  # a response to a request half sent waits until its future is there
            pass
        return await super().execute(taken_data)
