"""Waits on the world (arrival, the gripper, fresh inputs), counted on the node's clock.

In simulation every node runs with use_sim_time and the sim bridge publishes /clock: a loaded
machine slows the simulation and the waits on it alike, so it makes an episode slower, never a
failure. On a real robot the node's clock is the system time. A simulator whose clock stops
(frozen, killed) would make such a wait endless: a separate wall-clock guard reports it.
"""

from __future__ import annotations

import time

from rclpy.clock import Clock

STALL_TIMEOUT_S = 10.0  # wall s without the clock advancing: the simulator stalled


class WorldStalled(Exception):
    """The node's clock has not advanced for the stall timeout (wall seconds)."""


class WorldTimer:
    """Seconds on ``clock`` since the timer was made, with the wall-clock stall guard.

    Under use_sim_time rclpy's clock reads 0 until the first /clock message, and a restarted
    bridge starts its clock again from 0: readings of 0 and steps back add nothing, so a wait
    neither ends at once nor stretches by the clock's jump.
    """

    def __init__(self, clock: Clock, stall_timeout_s: float = STALL_TIMEOUT_S) -> None:
        self._clock = clock
        self._stall_timeout_s = stall_timeout_s
        self._last = clock.now().nanoseconds
        self._last_change = time.monotonic()
        self._elapsed_ns = 0

    def elapsed(self) -> float:
        """World seconds so far; WorldStalled when the clock stood still for the stall timeout."""
        now, wall = self._clock.now().nanoseconds, time.monotonic()
        if now != self._last:
            if self._last and now > self._last:
                self._elapsed_ns += now - self._last
            self._last, self._last_change = now, wall
        elif wall - self._last_change > self._stall_timeout_s:
            what = "no /clock message yet" if now == 0 else "its clock has not advanced"
            raise WorldStalled(f"the simulator stalled: {what} for {wall - self._last_change:.1f} s (wall clock)")
        return self._elapsed_ns * 1e-9
