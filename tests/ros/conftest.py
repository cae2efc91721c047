"""Fixtures of the ROS tests."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from ros_helpers import Graph


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    """A failed test of a node-process graph (a ``procs`` fixture) shows each node's log tail:
    what a node said is most often why a wait timed out."""
    outcome = yield
    report = outcome.get_result()
    procs = getattr(item, "funcargs", {}).get("procs")
    if report.when == "call" and report.failed and procs is not None:
        for name in procs.procs:
            report.sections.append((f"log of {name} (tail)", procs.log(name)[-2500:]))


@pytest.fixture
def graph() -> Iterator[Graph]:
    """A fresh context and executor per test, torn down in order."""
    g = Graph()
    try:
        yield g
    finally:
        g.close()
