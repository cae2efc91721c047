"""Shared fixtures. DDS traffic stays on this machine, on a random domain per run."""

from __future__ import annotations

import os
import random

import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 101)))


@pytest.fixture(scope="module")
def runner():
    """The scripted experts' motion planner (its own PyBullet client), one per test module."""
    from sim_bridge.expert import ExpertRunner  # pybullet loads only for the tests that use it

    r = ExpertRunner()
    yield r
    r.close()
