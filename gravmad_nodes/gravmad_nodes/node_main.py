"""The one way this project's node executables start, spin and shut down."""

from __future__ import annotations

from collections.abc import Callable

import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node


def run_node(make_node: Callable[[], Node], args: list[str] | None = None,
             executor: Callable[[], Executor] | None = None) -> None:
    """Init rclpy, build the node, spin it until Ctrl-C or shutdown, then clean up.

    A Ctrl-C while the node is still being built is a clean exit too: rclpy's signal handler
    shuts the context down, so the constructor fails with RCLError or ValueError, and the
    KeyboardInterrupt itself may only be raised later, while that failure is handled. The
    nested try catches it wherever it lands.
    """
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = make_node()
            if executor is None:
                rclpy.spin(node)
            else:
                spinner = executor()
                spinner.add_node(node)
                spinner.spin()
        except (RCLError, ValueError):
            if rclpy.ok():
                raise
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        try:
            rclpy.try_shutdown()
        except RCLError:  # the signal handler shut the context down between the check and the call
            pass
