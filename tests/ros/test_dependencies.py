"""Dependencies point one way: sim_bridge -> gravmad_nodes -> gravmad_core.

A static scan of every import (lazy ones inside functions too) between the top-level
packages, and the nodes of a real robot built in a process where sim_bridge cannot be
imported. PyBullet itself is not blocked there: gravmad_core uses it as the geometry engine
of its collision checking, forward kinematics and Set-of-Mark robot filter (a dependency of
gravmad-core, not of the simulator).
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from ros_helpers import make_tiny_checkpoint

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = {"gravmad_core": ROOT / "gravmad_core" / "gravmad_core",
            "gravmad_nodes": ROOT / "gravmad_nodes" / "gravmad_nodes",
            "sim_bridge": ROOT / "sim_bridge" / "sim_bridge"}
# What each package must not import: the simulator or the packages above it; the core no ROS either.
FORBIDDEN = {"gravmad_core": {"sim_bridge", "gravmad_nodes", "rclpy"}, "gravmad_nodes": {"sim_bridge"}}


def imported_packages(source: str) -> list[tuple[int, str]]:
    """(line, top-level package) of every absolute import in ``source``, wherever it sits, and of
    importlib.import_module / __import__ calls with a literal name."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name.partition(".")[0]) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module.partition(".")[0]))
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)
              and ast.unparse(node.func) in ("importlib.import_module", "import_module", "__import__")):
            found.append((node.lineno, node.args[0].value.partition(".")[0]))
    return found


@pytest.mark.parametrize("source", [
    "import sim_bridge",
    "import sim_bridge.tasks as tasks",
    "from sim_bridge.tasks import task_class",
    "def run():\n    from sim_bridge import foundation_glue\n",
    "import importlib\nimportlib.import_module('sim_bridge.tasks')",
])
def test_the_scan_finds_every_form_of_import(source: str) -> None:
    assert "sim_bridge" in {package for _, package in imported_packages(source)}


def test_no_import_points_the_wrong_way() -> None:
    edges: dict[tuple[str, str], list[str]] = {}
    for package, folder in PACKAGES.items():
        for path in sorted(folder.rglob("*.py")):
            for line, target in imported_packages(path.read_text()):
                if target != package and (target in PACKAGES or target == "rclpy"):
                    edges.setdefault((package, target), []).append(f"{path.relative_to(ROOT)}:{line}")
    wrong = {f"{a} -> {b}": places for (a, b), places in edges.items() if b in FORBIDDEN.get(a, ())}
    assert not wrong, wrong


# Run in a fresh interpreter: sim_bridge made unimportable before anything loads.
NO_SIMULATOR = textwrap.dedent('''
    import importlib
    import os
    import pkgutil
    import sys


    class NoSimulator:
        def find_spec(self, name, path=None, target=None):
            if name.partition(".")[0] == "sim_bridge":
                raise ModuleNotFoundError(f"No module named {name!r} (no simulator on this robot)")
            return None


    sys.meta_path.insert(0, NoSimulator())
    import gravmad_nodes
    import rclpy
    from rclpy.parameter import Parameter

    for module in pkgutil.iter_modules(gravmad_nodes.__path__):
        importlib.import_module(f"gravmad_nodes.{module.name}")

    from gravmad_nodes.camera_pose_node import CameraPoseNode
    from gravmad_nodes.detector_node import DetectorNode
    from gravmad_nodes.executor_node import ExecutorNode
    from gravmad_nodes.gravmap_node import GravMapNode
    from gravmad_nodes.planner_node import PlannerNode
    from gravmad_nodes.policy_node import PolicyNode

    checkpoint = Parameter("checkpoint", value=os.environ["TINY_CHECKPOINT"])
    rclpy.init()
    nodes = []
    try:
        # The real graph's nodes with its parameters (gravmad-bringup --graph real).
        nodes.append(CameraPoseNode())
        nodes.append(DetectorNode(parameter_overrides=[Parameter("backend", value="som")]))
        nodes.append(PlannerNode())
        nodes.append(GravMapNode(parameter_overrides=[checkpoint]))
        nodes.append(PolicyNode(parameter_overrides=[checkpoint, Parameter("check_success_service", value="")]))
        nodes.append(ExecutorNode())
        names = [node.get_name() for node in nodes]
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    assert "sim_bridge" not in sys.modules
    print("built and destroyed:", ", ".join(names))
''')


def test_the_nodes_of_a_real_robot_need_no_simulator(tmp_path) -> None:
    checkpoint = make_tiny_checkpoint(tmp_path / "tiny")
    # Not from the repository root, where `gravmad_nodes` would also name the project folder.
    proc = subprocess.run([sys.executable, "-c", NO_SIMULATOR], env={**os.environ, "TINY_CHECKPOINT": checkpoint},
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "built and destroyed: camera_pose, detector, planner, gravmap, policy, executor" in proc.stdout, proc.stdout
