"""colcon builds ros_ws with the wheels, and the node executables that `ros2 run` would start
(lib/<pkg>/<exe> under the package prefix that ament_index reports) run and join the graph.

The interface package takes one to two minutes to build on two cores, so by default it is
taken from the venv prefix, where the set-up command built it from the same CMakeLists with
plain cmake; GRAVMAD_SLOW_TESTS=1 builds it with colcon too.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.action import get_action_server_names_and_types_by_node
from ros_helpers import make_tiny_checkpoint, wait_for

ROOT = Path(__file__).resolve().parents[2]
VENV = Path(sys.prefix)
FULL = os.environ.get("GRAVMAD_SLOW_TESTS") == "1"


def _ros_env() -> dict[str, str]:
    env = dict(os.environ)
    env.update(PATH=f"{VENV / 'bin'}:{env['PATH']}", AMENT_PREFIX_PATH=str(VENV), CMAKE_PREFIX_PATH=str(VENV))
    return env


@pytest.fixture(scope="module")
def install(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("colcon")
    cmd = [str(VENV / "bin" / "colcon"), "--log-base", str(base / "log"), "build",
           "--base-paths", str(ROOT / "ros_ws" / "src"),
           "--build-base", str(base / "build"), "--install-base", str(base / "install"),
           "--cmake-args", "-DBUILD_TESTING=OFF", f"-DPython3_EXECUTABLE={sys.executable}"]
    if not FULL:
        cmd[4:4] = ["--packages-ignore", "gravmad_interfaces"]  # then found in the venv prefix
    done = subprocess.run(cmd, cwd=base, env=_ros_env(), capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return base / "install"


def _sourced(install: Path, command: str, **kwargs) -> subprocess.Popen[str]:
    """``command`` in bash after `source install/setup.bash`, as a user of the workspace runs it."""
    return subprocess.Popen(["bash", "-c", f"source {install}/setup.bash && exec {command}"],
                            env=_ros_env(), text=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, **kwargs)


def _serves(probe, node: str, action: str) -> bool:
    try:
        servers = get_action_server_names_and_types_by_node(probe, node, "/")
    except Exception:  # the node is not in the graph yet
        return False
    return any(name == action for name, _ in servers)


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory) -> str:
    return make_tiny_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny")


def _lookup_prefix(install: Path) -> Path:
    lookup = _sourced(install, f"{sys.executable} -c \"from ament_index_python.packages import get_package_prefix; "
                               "print(get_package_prefix('gravmad_nodes'))\"")
    return Path(lookup.communicate(timeout=60)[0].strip().splitlines()[-1])


def test_ros2_run_finds_the_packages(install: Path) -> None:
    prefix = _lookup_prefix(install)
    assert prefix == install / "gravmad_nodes"
    for exe in ("executor_node", "policy_node", "detector_node", "planner_node", "gravmap_node", "camera_pose_node"):
        assert os.access(prefix / "lib" / "gravmad_nodes" / exe, os.X_OK), exe
    assert (prefix / "share" / "gravmad_nodes" / "launch" / "sim.launch.py").is_file()
    assert (prefix / "share" / "gravmad_nodes" / "config" / "policy.yaml").is_file()
    assert (install / "sim_bridge" / "lib" / "sim_bridge" / "bridge_node").is_file()
    if FULL:
        check = _sourced(install, f"{sys.executable} -c \"import gravmad_interfaces; print(gravmad_interfaces.__file__)\"")
        assert str(install / "gravmad_interfaces") in check.communicate(timeout=60)[0]


@pytest.mark.parametrize("exe, action, params", [
    ("executor_node", "/execute_keypose", "-p scene_source:=none"),
    ("policy_node", "/run_episode", "-p checkpoint:={checkpoint}"),
])
def test_ros2_run_executable_joins_the_graph(install: Path, graph, tiny_checkpoint, exe, action, params) -> None:
    path = _lookup_prefix(install) / "lib" / "gravmad_nodes" / exe
    name = f"colcon_{exe}"
    node = _sourced(install, f"{path} --ros-args -r __node:={name} {params.format(checkpoint=tiny_checkpoint)}")
    try:
        probe = graph.node("probe")
        # Up means its action server is there (it joins the graph before creating it).
        wait_for(lambda: node.poll() is None and _serves(probe, name, action), 90.0,
                 f"{exe} started through ament_index to join the graph")
        node.send_signal(signal.SIGINT)
        output = node.communicate(timeout=30)[0]
        assert node.returncode == 0, output
        assert "Traceback" not in output, output
    finally:
        if node.poll() is None:
            node.kill()
            node.wait()
