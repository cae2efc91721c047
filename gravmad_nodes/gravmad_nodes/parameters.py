"""Range checks of numeric node parameters: one rule for every node, so that no parameter can
switch a node off (a rate of 1e-12 Hz, a timeout of 1e-300 s) or make it wait for ever (a
timeout of inf)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter

Range = tuple[float, float]  # (lowest, excluded; highest, included)
# Floors too: a limit of 1e-300 s is as useless as inf (found by benchmarks/fuzz_graph.py).
INPUT_TIMEOUT_RANGE: Range = (0.05, 30.0)  # s: a wait for a fresh camera frame or joint state


def check_ranges(params: Iterable[Parameter], ranges: Mapping[str, Range]) -> SetParametersResult:
    """Refuse a parameter of `ranges` whose value is not a finite number in (low, high]."""
    for param in params:
        if param.name not in ranges:
            continue
        low, high = ranges[param.name]
        value = param.value
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or not low < value <= high:
            return SetParametersResult(successful=False, reason=f"{param.name} must be in ({low:g}, {high:g}], "
                                                                f"got {value}")
    return SetParametersResult(successful=True)
