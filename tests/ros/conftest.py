"""Fixtures of the ROS tests."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from ros_helpers import Graph


@pytest.fixture
def graph() -> Iterator[Graph]:
    """A fresh context and executor per test, torn down in order."""
    g = Graph()
    try:
        yield g
    finally:
        g.close()
